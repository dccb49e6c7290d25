//! The op's passes over the pixels: the terms' values (with, when asked, the direct terms'
//! gradients from the same pass), the composed chain, and the backward pass.

use std::ops::Range;

use rayon::prelude::*;

use super::{Dims, Kept};
use crate::model::train::warp_rows::Row;
use crate::model::warp_op::Sample;

/// A displacement per pixel: `step(p) = a(p) − b(p)` for two fields (2 × HW each).
#[derive(Clone, Copy)]
struct Step<'a, T> {
    a: &'a [T],
    b: &'a [T],
}

impl<T: Sample> Step<'_, T> {
    /// The warp's taps of row `i` into `row`.
    #[inline(always)]
    fn taps(&self, d: Dims, row: &mut Row<T>, i: usize) {
        let (hw, r) = (d.hw(), i * d.w..(i + 1) * d.w);
        row.taps(i, &self.a[r.clone()], &self.b[r.clone()], &self.a[hw + r.start..], &self.b[hw + r.start..]);
    }
}

/// One L1 term: `|D(src, step) − target|` over all channels and pixels.
#[derive(Clone, Copy)]
struct Term<'a, T> {
    src: &'a [T],
    step: Step<'a, T>,
    target: &'a [T],
}

/// The frames and fields of a window, and its two direct terms for frame i + 1.
#[derive(Clone, Copy)]
struct Window<'a, T> {
    d: Dims,
    frames: &'a [T],
    fields: &'a [T],
}

impl<'a, T: Sample> Window<'a, T> {
    fn field(&self, i: usize) -> &'a [T] {
        let fld = 2 * self.d.hw();
        &self.fields[i * fld..][..fld]
    }

    fn frame(&self, i: usize) -> &'a [T] {
        let img = self.d.c * self.d.hw();
        &self.frames[i * img..][..img]
    }

    /// Frame i warped by x_{i+1} − x_i onto frame i + 1.
    fn pairwise(&self, i: usize) -> Term<'a, T> {
        Term { src: self.frame(i), step: Step { a: self.field(i + 1), b: self.field(i) }, target: self.frame(i + 1) }
    }

    /// Frame 0 warped by x_{i+1} − x_0 onto frame i + 1.
    fn summed(&self, i: usize) -> Term<'a, T> {
        Term { src: self.frame(0), step: Step { a: self.field(i + 1), b: self.field(0) }, target: self.frame(i + 1) }
    }
}

/// Runs `body(row, i, r)` for each image row i of `rows` (r: its pixels' range in a plane),
/// after making the row's taps of `step` in `row`, all compiled wide ([`crate::simd::wide`]:
/// `body` is marked `#[inline(always)]`).
#[inline(always)]
fn each_row<T: Sample>(d: Dims, step: Step<'_, T>, rows: Range<usize>, mut body: impl FnMut(&mut Row<T>, usize, Range<usize>)) {
    crate::simd::wide(
        #[inline(always)]
        || {
            let mut row = Row::new(d.h, d.w);
            for i in rows {
                step.taps(d, &mut row, i);
                body(&mut row, i, i * d.w..(i + 1) * d.w);
            }
        },
    );
}

/// The term's sum; the warped image goes to `out` when given.
fn l1_of_warp<T: Sample>(d: Dims, term: Term<'_, T>, mut out: Option<&mut [T]>) -> f64 {
    let Term { src, step, target } = term;
    let (hw, mut sum) = (d.hw(), 0f64);
    each_row(
        d,
        step,
        0..d.h,
        #[inline(always)]
        |row: &mut Row<T>, _, r: Range<usize>| {
            for ch in 0..d.c {
                row.sample(&src[ch * hw..(ch + 1) * hw]);
                sum += row.l1(&target[ch * hw + r.start..]);
                if let Some(o) = out.as_deref_mut() {
                    o[ch * hw + r.start..ch * hw + r.end].copy_from_slice(&row.v);
                }
            }
        },
    );
    sum
}

/// The term's sum, as [`l1_of_warp`] adds it, and its gradient with respect to the term's step
/// (`sign(D − target)·∂D/∂u` summed over the channels, where the unclamped sample was inside)
/// into `g` (2 × HW), from one pass.
fn l1_with_gradient<T: Sample>(d: Dims, term: Term<'_, T>, g: &mut [T]) -> f64 {
    let Term { src, step, target } = term;
    let (hw, mut sum) = (d.hw(), 0f64);
    let (gx, gy) = g.split_at_mut(hw);
    each_row(
        d,
        step,
        0..d.h,
        #[inline(always)]
        |row: &mut Row<T>, _, r: Range<usize>| {
            row.clear_gradient();
            for ch in 0..d.c {
                sum += row.l1_adjoint(&src[ch * hw..(ch + 1) * hw], &target[ch * hw + r.start..]);
            }
            row.add_gradient(&mut gx[r.clone()], &mut gy[r]);
        },
    );
    sum
}

/// The adjoint of one warp of the composed chain: `adj = scale · sign(D − target)` (the term's
/// L1 derivative) plus `carried` (the adjoint from the later warps, if any).
struct Adjoint<'a, T> {
    term: Term<'a, T>,
    scale: T,
    carried: Option<&'a [T]>,
}

/// The gradient of `Σ_ch,p adj(ch, p) · D(src, step)(ch, p)` with respect to the step for the
/// image rows `rows`, into `gx`, `gy` (those rows of the gradient's two planes); with `back`,
/// also accumulates the transposed warp of that adjoint (the gradient with respect to `src`).
fn warp_adjoint<T: Sample>(d: Dims, a: &Adjoint<'_, T>, rows: Range<usize>, gx: &mut [T], gy: &mut [T], mut back: Option<&mut [T]>) {
    let Term { src, step, target } = a.term;
    let (hw, w, first) = (d.hw(), d.w, rows.start);
    each_row(
        d,
        step,
        rows,
        #[inline(always)]
        |row: &mut Row<T>, i: usize, r: Range<usize>| {
            row.clear_gradient();
            for ch in 0..d.c {
                let plane = ch * hw..(ch + 1) * hw;
                row.adjoint(&src[plane.clone()], &target[plane.start + r.start..], a.scale, a.carried.map(|x| &x[plane.start + r.start..]));
                if let Some(bk) = back.as_deref_mut() {
                    row.scatter(&mut bk[plane]);
                }
            }
            let o = (i - first) * w;
            row.add_gradient(&mut gx[o..o + w], &mut gy[o..o + w]);
        },
    );
}

/// [`warp_adjoint`] over the whole image into `g` (2 × HW), the rows cut into one band per
/// thread of the pool (of at least 8 rows) and the bands made side by side. Each band scatters
/// into a plane of its own (the first into `back`, the others into `scratch`), added into
/// `back` after, band by band in order at every pixel (in parallel over the pixels).
fn warp_adjoint_bands<T: Sample>(d: Dims, a: &Adjoint<'_, T>, g: &mut [T], back: Option<&mut [T]>, scratch: &mut Vec<T>) {
    let (hw, img) = (d.hw(), d.c * d.hw());
    let per = d.h.div_ceil(rayon::current_num_threads().clamp(1, (d.h / 8).max(1)));
    let bands = d.h.div_ceil(per);
    let (gx, gy) = g.split_at_mut(hw);
    let rows = |b: usize| b * per..((b + 1) * per).min(d.h);
    let gs = gx.par_chunks_mut(per * d.w).zip(gy.par_chunks_mut(per * d.w));
    let Some(back) = back else {
        gs.enumerate().for_each(|(b, (gx, gy))| warp_adjoint(d, a, rows(b), gx, gy, None));
        return;
    };
    scratch.resize((bands - 1) * img, T::zero());
    scratch.par_chunks_mut(PIXELS_PER_TASK).for_each(|s| s.fill(T::zero()));
    let planes: Vec<&mut [T]> = std::iter::once(&mut *back).chain(scratch.chunks_mut(img)).collect();
    gs.zip(planes).enumerate().for_each(|(b, ((gx, gy), plane))| warp_adjoint(d, a, rows(b), gx, gy, Some(plane)));
    let scratch = &scratch[..];
    back.par_chunks_mut(PIXELS_PER_TASK).enumerate().for_each(|(k, out)| {
        for part in scratch.chunks(img) {
            for (v, &p) in out.iter_mut().zip(&part[k * PIXELS_PER_TASK..]) {
                *v = *v + p;
            }
        }
    });
}

/// Values per task where [`warp_adjoint_bands`] zeroes and adds its planes in parallel.
const PIXELS_PER_TASK: usize = 16384;

/// The composed chain g₀ = f₀, gᵢ₊₁ = D(gᵢ, xᵢ₊₁ − xᵢ): returns g₁ … gₙ₋₁ back to back and Σ|gᵢ₊₁ − fᵢ₊₁|.
fn chain<T: Sample>(win: Window<'_, T>) -> (Vec<T>, f64) {
    let (d, img) = (win.d, win.d.c * win.d.hw());
    let mut gs = vec![T::zero(); (d.n - 1) * img];
    let mut sum = 0.0;
    for i in 0..d.n - 1 {
        let (done, rest) = gs.split_at_mut(i * img);
        let src = if i == 0 { win.frame(0) } else { &done[(i - 1) * img..] };
        sum += l1_of_warp(d, Term { src, ..win.pairwise(i) }, Some(&mut rest[..img]));
    }
    (gs, sum)
}

/// Adds two `(pairwise, summed)` sums.
fn add(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 + b.0, a.1 + b.1)
}

/// The direct terms' sums `(pairwise, summed)`.
fn direct_values<T: Sample>(win: Window<'_, T>) -> (f64, f64) {
    let d = win.d;
    (0..d.n - 1)
        .into_par_iter()
        .map(|i| (l1_of_warp(d, win.pairwise(i), None), l1_of_warp(d, win.summed(i), None)))
        .reduce(|| (0.0, 0.0), add)
}

/// The direct terms' sums `(pairwise, summed)` and their unit gradients (as [`Kept::direct`]
/// holds them), from the same passes.
fn direct_gradients<T: Sample>(win: Window<'_, T>) -> ((f64, f64), Vec<T>) {
    let (d, fld) = (win.d, 2 * win.d.hw());
    let mut g = vec![T::zero(); (d.n - 1) * 2 * fld];
    let sums = g
        .par_chunks_mut(2 * fld)
        .enumerate()
        .map(|(i, g)| {
            let (pw, sm) = g.split_at_mut(fld);
            (l1_with_gradient(d, win.pairwise(i), pw), l1_with_gradient(d, win.summed(i), sm))
        })
        .reduce(|| (0.0, 0.0), add);
    (sums, g)
}

/// The three terms' means, and what the backward pass will want.
pub(super) fn forward<T: Sample>(d: Dims, frames: &[T], fields: &[T], gradients: bool) -> ([f64; 3], Kept<T>) {
    let win = Window { d, frames, fields };
    let direct = || {
        if gradients {
            let (sums, g) = direct_gradients(win);
            (sums, Some(g))
        } else {
            (direct_values(win), None)
        }
    };
    let (((pairwise, summed), direct), (chain, composed)) = rayon::join(direct, || chain(win));
    let count = d.count();
    ([pairwise / count, summed / count, composed / count], Kept { chain, direct })
}

/// The gradient with respect to the fields of `gp·pairwise + gs·summed + gc·composed`, from
/// what the forward pass kept (or computing it again where it kept nothing).
pub(super) fn backward<T: Sample>(d: Dims, frames: &[T], fields: &[T], grad: [T; 3], kept: Option<&Kept<T>>) -> Vec<T> {
    let win = Window { d, frames, fields };
    let (img, fld) = (d.c * d.hw(), 2 * d.hw());
    let count = T::from(d.count()).unwrap_or(T::one());
    let [gp, gs, gc] = grad.map(|g| g / count);
    let (made_direct, made_chain);
    let direct = match kept.and_then(|k| k.direct.as_deref()) {
        Some(g) => g,
        None => {
            made_direct = direct_gradients(win).1;
            &made_direct[..]
        }
    };
    let chain_frames = match kept {
        Some(k) => &k.chain[..],
        None => {
            made_chain = chain(win).0;
            &made_chain[..]
        }
    };
    // The composed chain's gradient with respect to each step, last step first; `carried`:
    // the gradient with respect to g_{i+1} brought back from the later steps.
    let mut steps = vec![T::zero(); (d.n - 1) * fld];
    let (mut carried, mut next, mut scratch) = (vec![T::zero(); img], vec![T::zero(); img], Vec::new());
    for i in (0..d.n - 1).rev() {
        let src = if i == 0 { win.frame(0) } else { &chain_frames[(i - 1) * img..][..img] };
        let a = Adjoint { term: Term { src, ..win.pairwise(i) }, scale: gc, carried: Some(&carried) };
        next.fill(T::zero());
        let back = if i == 0 { None } else { Some(next.as_mut_slice()) };
        warp_adjoint_bands(d, &a, &mut steps[i * fld..][..fld], back, &mut scratch);
        std::mem::swap(&mut carried, &mut next);
    }
    let mut out = vec![T::zero(); d.n * fld];
    for i in 0..d.n - 1 {
        let (pw, sm) = direct[i * 2 * fld..][..2 * fld].split_at(fld);
        let cs = &steps[i * fld..][..fld];
        for k in 0..fld {
            let (step, from_first) = (gp * pw[k] + cs[k], gs * sm[k]);
            out[(i + 1) * fld + k] = out[(i + 1) * fld + k] + step + from_first;
            out[i * fld + k] = out[i * fld + k] - step;
            out[k] = out[k] - from_first;
        }
    }
    out
}
