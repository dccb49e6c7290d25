use super::*;

/// The linear system of one fixed-point iteration:
/// `du = inv_u · (cu + Σ_n s_n du_n − a12 dv)` and likewise for `dv`; its interleaved
/// red–black sweep is the reference for the colour-packed one (`flow::sor`).
struct System<'a> {
    w: usize,
    h: usize,
    eh: &'a [f32],
    ev: &'a [f32],
    a12: &'a [f32],
    cu: &'a [f32],
    cv: &'a [f32],
    inv_u: &'a [f32],
    inv_v: &'a [f32],
}

impl System<'_> {
    /// Updates pixel `q` given the weighted sums of its neighbours' increments.
    #[inline(always)]
    fn update(&self, q: usize, nu: f32, nv: f32, du: &mut [f32], dv: &mut [f32], omega: f32) {
        let new_u = (self.cu[q] + nu - self.a12[q] * dv[q]) * self.inv_u[q];
        du[q] += omega * (new_u - du[q]);
        let new_v = (self.cv[q] + nv - self.a12[q] * du[q]) * self.inv_v[q];
        dv[q] += omega * (new_v - dv[q]);
    }

    /// One in-place red–black Gauss–Seidel sweep with over-relaxation `omega`: first the pixels
    /// with x + y even, then the odd ones. A pixel's four neighbours all have the other colour,
    /// so the updates within a colour are independent: no chain of dependent updates along a
    /// row (a raster sweep waits for each left neighbour), which the CPU can overlap. Interior
    /// pixels take a branch-free path, border pixels check their neighbours.
    fn sweep(&self, du: &mut [f32], dv: &mut [f32], omega: f32) {
        for colour in 0..2 {
            self.sweep_colour(du, dv, omega, colour);
        }
    }

    /// The half sweep over the pixels with (x + y) % 2 == `colour`.
    fn sweep_colour(&self, du: &mut [f32], dv: &mut [f32], omega: f32, colour: usize) {
        let (w, h, eh, ev) = (self.w, self.h, self.eh, self.ev);
        let border = |q: usize, x: usize, y: usize, du: &mut [f32], dv: &mut [f32]| {
            let (mut nu, mut nv) = (0f32, 0f32);
            let mut add = |o: usize, s: f32| {
                nu += s * du[o];
                nv += s * dv[o];
            };
            if x > 0 {
                add(q - 1, eh[q - 1]);
            }
            if x + 1 < w {
                add(q + 1, eh[q]);
            }
            if y > 0 {
                add(q - w, ev[q - w]);
            }
            if y + 1 < h {
                add(q + w, ev[q]);
            }
            self.update(q, nu, nv, du, dv, omega);
        };
        for y in 0..h {
            let row = y * w;
            // The first x of this row with the colour.
            let first = (colour + y) % 2;
            if y == 0 || y + 1 == h || w < 3 {
                for x in (first..w).step_by(2) {
                    border(row + x, x, y, du, dv);
                }
                continue;
            }
            if first == 0 {
                border(row, 0, y, du, dv);
            }
            let start = if first == 0 { 2 } else { 1 };
            for x in (start..w - 1).step_by(2) {
                let q = row + x;
                let (l, r, u, d) = (eh[q - 1], eh[q], ev[q - w], ev[q]);
                let nu = l * du[q - 1] + r * du[q + 1] + u * du[q - w] + d * du[q + w];
                let nv = l * dv[q - 1] + r * dv[q + 1] + u * dv[q - w] + d * dv[q + w];
                self.update(q, nu, nv, du, dv, omega);
            }
            if (w - 1) % 2 == first {
                border(row + w - 1, w - 1, y, du, dv);
            }
        }
    }
}

/// The colour-packed sweeps equal, to the bit, the interleaved red–black sweeps.
#[test]
fn packed_sweeps_match_the_interleaved_ones() {
    // 160 × 120: each colour's half sweep runs in two bands of rows.
    for (w, h) in [(7usize, 5usize), (8, 6), (1, 4), (5, 1), (160, 120)] {
        let n = w * h;
        let val = |i: usize, k: usize| ((i * 29 + k * 13) % 19) as f32 / 19.0;
        let mut eh: Vec<f32> = (0..n).map(|i| val(i, 1)).collect();
        let mut ev: Vec<f32> = (0..n).map(|i| val(i, 2)).collect();
        for y in 0..h {
            eh[y * w + w - 1] = 0.0;
        }
        for x in 0..w {
            ev[(h - 1) * w + x] = 0.0;
        }
        let a12: Vec<f32> = (0..n).map(|i| val(i, 3) * 0.2 - 0.1).collect();
        let cu: Vec<f32> = (0..n).map(|i| val(i, 4) - 0.5).collect();
        let cv: Vec<f32> = (0..n).map(|i| val(i, 5) - 0.5).collect();
        let inv_u: Vec<f32> = (0..n).map(|i| 1.0 / (1.0 + val(i, 6) + eh[i] + ev[i])).collect();
        let inv_v: Vec<f32> = (0..n).map(|i| 1.0 / (1.0 + val(i, 7) + eh[i] + ev[i])).collect();
        let (mut du, mut dv): (Vec<f32>, Vec<f32>) = ((0..n).map(|i| val(i, 8) - 0.5).collect(), (0..n).map(|i| val(i, 9) - 0.5).collect());
        let mut packed = Packed::new(w, h);
        packed.load(&Coefficients { eh: &eh, ev: &ev, a12: &a12, cu: &cu, cv: &cv, inv_u: &inv_u, inv_v: &inv_v }, &du, &dv);
        let sys = System { w, h, eh: &eh, ev: &ev, a12: &a12, cu: &cu, cv: &cv, inv_u: &inv_u, inv_v: &inv_v };
        for _ in 0..3 {
            sys.sweep(&mut du, &mut dv, 1.9);
            packed.sweep(1.9);
        }
        let (mut pu, mut pv) = (vec![0f32; n], vec![0f32; n]);
        packed.store(&mut pu, &mut pv);
        assert_eq!(pu, du, "{w}×{h}");
        assert_eq!(pv, dv, "{w}×{h}");
    }
}

/// The tensors, computed as planes in bands of rows, equal a per-pixel computation of the
/// same formulas (the first implementation's loop, over interleaved tensors).
#[test]
fn tensors_match_the_per_pixel_formulas() {
    // 150 × 120: split into bands; 5 × 3: tiny; flows that leave the source somewhere.
    for (w, h) in [(5usize, 3usize), (150, 120)] {
        let n = w * h;
        let val = |i: usize, k: usize| ((i * 37 + k * 11) % 29) as f32 / 29.0;
        let t = Plane { w, h, data: (0..n).map(|i| val(i, 1) * val(i / w, 2)).collect() };
        let s = Plane { w, h, data: (0..n).map(|i| val(i, 3)).collect() };
        let f = Field { w, h, u: (0..n).map(|i| (val(i, 4) - 0.5) * 4.0).collect(), v: (0..n).map(|i| (val(i, 5) - 0.5) * 3.0).collect() };
        let (jd, jg) = tensors(&t, &s, &f);
        // The reference: every derivative by its definition, pixel by pixel.
        let warped = Plane { w, h, data: (0..n).map(|q| s.sample((q % w) as f32 + f.u[q], (q / w) as f32 + f.v[q])).collect() };
        let d = |p: &Plane, x: usize, y: usize, along_x: bool| -> f32 {
            let (lo, hi) = if along_x {
                ((x.saturating_sub(1), y), ((x + 1).min(w - 1), y))
            } else {
                ((x, y.saturating_sub(1)), (x, (y + 1).min(h - 1)))
            };
            let span = if along_x { hi.0 - lo.0 } else { hi.1 - lo.1 };
            (p.at(hi.0, hi.1) - p.at(lo.0, lo.1)) / span.max(1) as f32
        };
        let field = |p: &Plane, along_x: bool| Plane { w, h, data: (0..n).map(|q| d(p, q % w, q / w, along_x)).collect() };
        let (wx, wy, tx, ty) = (field(&warped, true), field(&warped, false), field(&t, true), field(&t, false));
        let (wxx, wxy, wyy) = (field(&wx, true), field(&wx, false), field(&wy, false));
        let (txx, txy, tyy) = (field(&tx, true), field(&tx, false), field(&ty, false));
        let zeta2 = ZETA * ZETA;
        let mut outside = 0;
        for q in 0..n {
            let (sx, sy) = ((q % w) as f32 + f.u[q], (q / w) as f32 + f.v[q]);
            let got_d: Tensor = std::array::from_fn(|k| jd.plane(k)[q]);
            let got_g: Tensor = std::array::from_fn(|k| jg.plane(k)[q]);
            if !((0.0..=(w - 1) as f32).contains(&sx) && (0.0..=(h - 1) as f32).contains(&sy)) {
                outside += 1;
                assert_eq!((got_d, got_g), ([0.0; 6], [0.0; 6]), "pixel {q} samples outside the source");
                continue;
            }
            let avg = |a: &Plane, b: &Plane| 0.5 * (a.data[q] + b.data[q]);
            let (ix, iy, iz) = (avg(&wx, &tx), avg(&wy, &ty), warped.data[q] - t.data[q]);
            let (ixx, ixy, iyy) = (avg(&wxx, &txx), avg(&wxy, &txy), avg(&wyy, &tyy));
            let (ixz, iyz) = (wx.data[q] - tx.data[q], wy.data[q] - ty.data[q]);
            let nd = 1.0 / (ix * ix + iy * iy + zeta2);
            let want_d = [nd * ix * ix, nd * ix * iy, nd * iy * iy, nd * ix * iz, nd * iy * iz, nd * iz * iz];
            let (nx, ny) = (1.0 / (ixx * ixx + ixy * ixy + zeta2), 1.0 / (ixy * ixy + iyy * iyy + zeta2));
            let want_g = [
                nx * ixx * ixx + ny * ixy * ixy,
                nx * ixx * ixy + ny * ixy * iyy,
                nx * ixy * ixy + ny * iyy * iyy,
                nx * ixx * ixz + ny * ixy * iyz,
                nx * ixy * ixz + ny * iyy * iyz,
                nx * ixz * ixz + ny * iyz * iyz,
            ];
            assert_eq!((got_d, got_g), (want_d, want_g), "pixel {q} of {w}×{h}");
        }
        assert!(outside > 0 && outside < n, "{outside} of {n} pixels sample outside");
    }
}

/// The two-pass freeze, packed a row at a time, equals, to the bit, one raster pass that reads its left and upper
/// neighbours' fresh edge weights (the first implementation, kept here as the reference).
#[test]
fn freeze_matches_the_raster_pass() {
    // 130 × 70: both passes run in two bands of rows; 7 × 5 and 6 × 4: odd and even widths.
    for (w, h) in [(7usize, 5usize), (6, 4), (1, 3), (130, 70)] {
        freeze_matches_the_raster_pass_at(w, h);
    }
}

fn freeze_matches_the_raster_pass_at(w: usize, h: usize) {
    let n = w * h;
    let val = |i: usize, k: usize| (((i * 31 + k * 17) % 23) as f32 / 23.0 - 0.4) * 0.7;
    let jd: Vec<Tensor> = (0..n).map(|i| std::array::from_fn(|k| val(i, k).abs())).collect();
    let jg: Vec<Tensor> = (0..n).map(|i| std::array::from_fn(|k| val(i, k + 6).abs() * 0.5)).collect();
    let f = Field { w, h, u: (0..n).map(|i| val(i, 1) * 3.0).collect(), v: (0..n).map(|i| val(i, 2) * 2.0).collect() };
    let du: Vec<f32> = (0..n).map(|i| val(i, 3) * 0.3).collect();
    let dv: Vec<f32> = (0..n).map(|i| val(i, 4) * 0.2).collect();
    let p = FlowParams::default();
    let mut fz = Frozen::new(n);
    let mut packed = Packed::new(w, h);
    let (sd, sg) = (Soa::from(&jd), Soa::from(&jg));
    fz.freeze(&Current { w, h, jd: &sd, jg: &sg, f: &f, du: &du, dv: &dv, p: &p }, &mut packed);
    let mut want = [vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0f32; n]];
    for y in 0..h {
        for x in 0..w {
            let q = y * w + x;
            let (a, b) = (du[q], dv[q]);
            let wd = p.delta * psi_prime(quadratic(&jd[q], a, b));
            let wg = p.gamma * psi_prime(quadratic(&jg[q], a, b));
            let (d, g) = (&jd[q], &jg[q]);
            let (r, o) = (if x + 1 < w { q + 1 } else { q }, if y + 1 < h { q + w } else { q });
            let (u0, v0) = (f.u[q] + a, f.v[q] + b);
            let (ux, uy) = (f.u[r] + du[r] - u0, f.u[o] + du[o] - u0);
            let (vx, vy) = (f.v[r] + dv[r] - v0, f.v[o] + dv[o] - v0);
            let sm = p.alpha * psi_prime(ux * ux + uy * uy + vx * vx + vy * vy);
            want[0][q] = if x + 1 < w { sm } else { 0.0 };
            want[1][q] = if y + 1 < h { sm } else { 0.0 };
            let mut edges = [(r, want[0][q]), (o, want[1][q]), (q, 0.0), (q, 0.0)];
            if x > 0 {
                edges[2] = (q - 1, want[0][q - 1]);
            }
            if y > 0 {
                edges[3] = (q - w, want[1][q - w]);
            }
            let (mut sw, mut su, mut sv) = (0f32, 0f32, 0f32);
            for (k, e) in edges {
                sw += e;
                su += e * (f.u[k] - f.u[q]);
                sv += e * (f.v[k] - f.v[q]);
            }
            want[2][q] = wd * d[1] + wg * g[1];
            want[3][q] = su - (wd * d[3] + wg * g[3]);
            want[4][q] = sv - (wd * d[4] + wg * g[4]);
            want[5][q] = 1.0 / (wd * d[0] + wg * g[0] + sw).max(1e-12);
            want[6][q] = 1.0 / (wd * d[2] + wg * g[2] + sw).max(1e-12);
        }
    }
    assert_eq!(fz.eh, want[0], "eh at {w}×{h}");
    assert_eq!(fz.ev, want[1], "ev at {w}×{h}");
    // The rest: the reference coefficients packed the same way (the packing itself is checked
    // by the sweeps test above against the interleaved sweeps).
    let [eh, ev, a12, cu, cv, inv_u, inv_v] = &want;
    let mut reference = Packed::new(w, h);
    reference.load(&Coefficients { eh, ev, a12, cu, cv, inv_u, inv_v }, &du, &dv);
    assert!(packed == reference, "the packed system at {w}×{h}");
}
