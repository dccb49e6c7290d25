//! Edge-aware second-order smoothness of the learned steps: the step
//! fields x(z_{i+1}) − x(z_i) at the decoder's native resolution should bend only where the
//! picture has an edge (a moving arm over a still wall), so their second differences are
//! penalised with the weight exp(−[`EDGE`]·|∂I|) of frame i's brightness gradient (per
//! full-resolution pixel, on the frame box-averaged to the field's grid).

use candle_core::{Device, Result, Tensor};

/// How fast the penalty fades at an edge: exp(−150·|∂I|) (I in [0, 1] per pixel).
pub const EDGE: f32 = 150.0;
/// The robust penalty's ε: √(d² + ε²).
const EPS: f64 = 1e-3;

/// The edge weights of `n` frames (`pixels`: n × res × res × 3, u8) on an `r × r` grid: for
/// the x second differences `(n, 1, r, r − 2)` at the inner columns, for y `(n, 1, r − 2, r)`.
///
/// # Panics
/// If `res` is not a multiple of `r`, or `r < 3`.
pub fn edge_weights(pixels: &[u8], n: usize, res: usize, r: usize) -> Result<(Tensor, Tensor)> {
    assert!(r >= 3 && res.is_multiple_of(r), "edge weights: a {res}² frame on a {r}² grid");
    let cell = res / r;
    let (mut wx, mut wy) = (Vec::with_capacity(n * r * (r - 2)), Vec::with_capacity(n * (r - 2) * r));
    for f in 0..n {
        let frame = &pixels[f * res * res * 3..(f + 1) * res * res * 3];
        // Grey (channel mean) averaged over each cell, in [0, 1].
        let mut grey = vec![0f32; r * r];
        for y in 0..res {
            for x in 0..res {
                let p = (y * res + x) * 3;
                let v = (f32::from(frame[p]) + f32::from(frame[p + 1]) + f32::from(frame[p + 2])) / (3.0 * 255.0);
                grey[(y / cell) * r + x / cell] += v / (cell * cell) as f32;
            }
        }
        // Central differences across two cells, per full-resolution pixel.
        let per_pixel = 1.0 / (2 * cell) as f32;
        for y in 0..r {
            for x in 1..r - 1 {
                wx.push((-EDGE * (grey[y * r + x + 1] - grey[y * r + x - 1]).abs() * per_pixel).exp());
            }
        }
        for y in 1..r - 1 {
            for x in 0..r {
                wy.push((-EDGE * (grey[(y + 1) * r + x] - grey[(y - 1) * r + x]).abs() * per_pixel).exp());
            }
        }
    }
    Ok((Tensor::from_vec(wx, (n, 1, r, r - 2), &Device::Cpu)?, Tensor::from_vec(wy, (n, 1, r - 2, r), &Device::Cpu)?))
}

/// The smoothness term of `steps` `(m, 2, r, r)` with the weights of their first frames:
/// the mean over both components and every inner position of w·√(d² + ε²), d the second
/// difference along x (and along y).
pub fn loss(steps: &Tensor, wx: &Tensor, wy: &Tensor) -> Result<Tensor> {
    let r = steps.dim(3)?;
    let second = |dim: usize| -> Result<Tensor> {
        let n = r - 2;
        let mid = (steps.narrow(dim, 1, n)? * 2.0)?;
        (steps.narrow(dim, 2, n)? + steps.narrow(dim, 0, n)?)? - mid
    };
    let robust = |d: Tensor| -> Result<Tensor> { (d.sqr()? + EPS * EPS)?.sqrt() };
    let sx = robust(second(3)?)?.broadcast_mul(wx)?;
    let sy = robust(second(2)?)?.broadcast_mul(wy)?;
    let count = (sx.elem_count() + sy.elem_count()) as f64;
    (sx.sum_all()? + sy.sum_all()?)? / count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_field_costs_nothing_and_a_kink_costs_less_at_an_edge() -> Result<()> {
        let (res, r) = (16, 8);
        // Two frames: flat grey, and black | white split at column 8 (cell column 4).
        let flat = vec![128u8; res * res * 3];
        let split: Vec<u8> = (0..res * res * 3).map(|q| if (q / 3) % res >= 8 { 255 } else { 0 }).collect();
        let (wx, wy) = edge_weights(&[flat, split].concat(), 2, res, r)?;
        let (wxv, wyv) = (wx.flatten_all()?.to_vec1::<f32>()?, wy.flatten_all()?.to_vec1::<f32>()?);
        assert!(wxv[..r * (r - 2)].iter().all(|&w| (w - 1.0).abs() < 1e-6), "flat frame: weight 1");
        assert!(wyv.iter().all(|&w| (w - 1.0).abs() < 1e-6), "no edge along y: weight 1");
        // Across the split (inner columns 3 and 4 of the grid, indices 2 and 3) the weight is
        // exp(−150 · 1/4): the brightness jumps by 1 over two 2-px cells.
        let at = |x: usize| wxv[r * (r - 2) + x];
        assert!((at(2) - (-150.0f32 / 4.0).exp()).abs() < 1e-9 && (at(3) - at(2)).abs() < 1e-9, "{} {}", at(2), at(3));
        assert!((at(0) - 1.0).abs() < 1e-6);

        // A linear ramp in x: zero second difference (only ε is left).
        let ramp: Vec<f32> = (0..2 * 2 * r * r).map(|q| (q % r) as f32 * 0.5).collect();
        let ramp = Tensor::from_vec(ramp, (2, 2, r, r), &Device::Cpu)?;
        let floor = loss(&ramp, &wx, &wy)?.to_scalar::<f32>()?;
        assert!(floor < 1.1e-3, "{floor}");
        // A kink at column 4 in both steps: the flat frame pays for it, the split frame
        // (whose edge is there) hardly does.
        let kink: Vec<f32> = (0..r * r).map(|q| ((q % r) as f32 - 4.0).abs()).collect();
        let one = |frame: usize| -> Result<f32> {
            let steps = Tensor::from_vec([kink.clone(), kink.clone()].concat(), (1, 2, r, r), &Device::Cpu)?;
            loss(&steps, &wx.narrow(0, frame, 1)?, &wy.narrow(0, frame, 1)?)?.to_scalar::<f32>()
        };
        let (flat_cost, edge_cost) = (one(0)?, one(1)?);
        // Flat: second difference 2 at one inner column of r − 2 in x, per row, for both
        // components; nothing along y: 2·r·2 / (2·r·(r − 2) + 2·(r − 2)·r).
        let want = (2.0 * r as f32 * 2.0) / (2.0 * (r * (r - 2)) as f32 * 2.0);
        assert!((flat_cost - want).abs() < 2e-3, "{flat_cost} vs {want}");
        assert!(edge_cost < 0.05 * flat_cost, "edge {edge_cost} vs flat {flat_cost}");
        Ok(())
    }
}
