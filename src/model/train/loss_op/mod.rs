//! The warp loss of a window (see [`super::loss`]) as one candle custom op: the three L1 terms
//! computed in single passes over the pixels, and their gradient with respect to the fields
//! written directly, instead of ~20 full-resolution tensor ops (warps, differences, `abs`,
//! means, a `cat` of the composed frames) whose intermediates the graph keeps for backward.
//!
//! Same arithmetic as the graph: the bilinear warp of [`crate::model::warp_op`] (clamped
//! borders, no derivative where the unclamped position leaves the image), `abs`'s derivative
//! +1 at 0 as candle's, each term the mean over `(n − 1)·C·H·W` values. The pairwise and
//! summed terms of different frames run in parallel, beside the composed chain (sequential by
//! nature: each warp samples the previous one). Frames are data: no gradient flows to them.
//! The loops over each image run a row at a time ([`super::warp_rows`]).

use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::warp_rows::Row;
use crate::model::warp_op::Sample;
use crate::model::{cpu_slice, with_f32};

/// The three terms `[pairwise, summed, composed]` of the warp loss of `frames` `(n, C, H, W)`
/// by `fields` `(n, 2, H, W)`, as a `(3,)` tensor differentiable in `fields`.
pub fn warp_loss_terms(frames: &Tensor, fields: &Tensor) -> Result<Tensor> {
    frames.contiguous()?.apply_op2(&fields.contiguous()?, WarpLossOp::default())
}

/// The op keeps the composed chain's frames g₁ … gₙ₋₁ from its forward pass for its backward
/// pass, which otherwise computes them again (31 sequential warps of a batch of 32).
#[derive(Default)]
struct WarpLossOp {
    chain32: std::sync::Mutex<Option<Vec<f32>>>,
    chain64: std::sync::Mutex<Option<Vec<f64>>>,
}

#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
}

impl Dims {
    fn hw(self) -> usize {
        self.h * self.w
    }

    /// Number of values each term averages.
    fn count(self) -> f64 {
        ((self.n - 1) * self.c * self.hw()) as f64
    }
}

fn dims(frames: &Shape, fields: &Shape) -> Result<Dims> {
    let (n, c, h, w) = frames.dims4()?;
    let (nf, two, fh, fw) = fields.dims4()?;
    if nf != n || two != 2 || fh != h || fw != w {
        candle_core::bail!("warp loss: fields {:?} do not match frames {:?}", fields.dims(), frames.dims());
    }
    if n < 2 || h < 2 || w < 2 {
        candle_core::bail!("warp loss needs at least 2 frames of at least 2x2, got {:?}", frames.dims());
    }
    Ok(Dims { n, c, h, w })
}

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

/// The term's sum; the warped image goes to `out` when given.
fn l1_of_warp<T: Sample>(d: Dims, term: Term<'_, T>, mut out: Option<&mut [T]>) -> f64 {
    crate::simd::wide(
        #[inline(always)]
        || {
            let Term { src, step, target } = term;
            let (hw, w, mut sum) = (d.hw(), d.w, 0f64);
            let mut row = Row::new(d.h, d.w);
            for i in 0..d.h {
                let r = i * w..(i + 1) * w;
                step.taps(d, &mut row, i);
                for ch in 0..d.c {
                    row.sample(&src[ch * hw..(ch + 1) * hw]);
                    sum += row.l1(&target[ch * hw + r.start..]);
                    if let Some(o) = out.as_deref_mut() {
                        o[ch * hw + r.start..ch * hw + r.end].copy_from_slice(&row.v);
                    }
                }
            }
            sum
        },
    )
}

/// The gradient of `Σ_ch,p adj(ch, p) · D(src, step)(ch, p)` with respect to the term's step,
/// into `g` (2 × HW), where `adj` is `scale · sign(D − target)` (the term's L1 derivative)
/// plus `extra` (when given). With `back`, also accumulates the gradient with respect to `src`
/// (the transposed warp of that adjoint) into it.
fn warp_adjoint<T: Sample>(d: Dims, term: Term<'_, T>, scale: T, extra: Option<&[T]>, g: &mut [T], mut back: Option<&mut [T]>) {
    crate::simd::wide(
        #[inline(always)]
        || {
            let Term { src, step, target } = term;
            let (hw, w) = (d.hw(), d.w);
            let mut row = Row::new(d.h, d.w);
            for i in 0..d.h {
                let r = i * w..(i + 1) * w;
                step.taps(d, &mut row, i);
                row.clear_gradient();
                for ch in 0..d.c {
                    let plane = ch * hw..(ch + 1) * hw;
                    row.adjoint(&src[plane.clone()], &target[plane.start + r.start..], scale, extra.map(|x| &x[plane.start + r.start..]));
                    if let Some(bk) = back.as_deref_mut() {
                        row.scatter(&mut bk[plane]);
                    }
                }
                let (gx, gy) = g.split_at_mut(hw);
                row.add_gradient(&mut gx[r.clone()], &mut gy[r]);
            }
        },
    );
}

/// The composed chain g₀ = f₀, gᵢ₊₁ = D(gᵢ, xᵢ₊₁ − xᵢ): returns g₁ … gₙ₋₁ back to back and Σ|gᵢ₊₁ − fᵢ₊₁|.
fn chain<T: Sample>(d: Dims, frames: &[T], fields: &[T]) -> (Vec<T>, f64) {
    let (img, fld) = (d.c * d.hw(), 2 * d.hw());
    let mut gs = vec![T::zero(); (d.n - 1) * img];
    let mut sum = 0.0;
    for i in 0..d.n - 1 {
        let step = Step { a: &fields[(i + 1) * fld..][..fld], b: &fields[i * fld..][..fld] };
        let (done, rest) = gs.split_at_mut(i * img);
        let src = if i == 0 { &frames[..img] } else { &done[(i - 1) * img..] };
        sum += l1_of_warp(d, Term { src, step, target: &frames[(i + 1) * img..][..img] }, Some(&mut rest[..img]));
    }
    (gs, sum)
}

fn forward<T: Sample>(d: Dims, frames: &[T], fields: &[T]) -> ([f64; 3], Vec<T>) {
    let (img, fld) = (d.c * d.hw(), 2 * d.hw());
    let field = |i: usize| &fields[i * fld..][..fld];
    let frame = |i: usize| &frames[i * img..][..img];
    let ((pairwise, summed), (gs, composed)) = rayon::join(
        || {
            (0..d.n - 1)
                .into_par_iter()
                .map(|i| {
                    let p = l1_of_warp(d, Term { src: frame(i), step: Step { a: field(i + 1), b: field(i) }, target: frame(i + 1) }, None);
                    let s = l1_of_warp(d, Term { src: frame(0), step: Step { a: field(i + 1), b: field(0) }, target: frame(i + 1) }, None);
                    (p, s)
                })
                .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
        },
        || chain(d, frames, fields),
    );
    let count = d.count();
    ([pairwise / count, summed / count, composed / count], gs)
}

/// The gradient with respect to the fields of `gp·pairwise + gs·summed + gc·composed`;
/// `kept`: the composed chain's frames from the forward pass, if kept.
fn backward<T: Sample>(d: Dims, frames: &[T], fields: &[T], grad: [T; 3], kept: Option<&[T]>) -> Vec<T> {
    let (img, fld) = (d.c * d.hw(), 2 * d.hw());
    let count = T::from(d.count()).unwrap_or(T::one());
    let [gp, gs, gc] = grad.map(|g| g / count);
    let field = |i: usize| &fields[i * fld..][..fld];
    let frame = |i: usize| &frames[i * img..][..img];
    // Per frame i: the gradient with respect to step i of the pairwise term and to x_{i+1} − x₀
    // of the summed term; and the composed chain's gradient with respect to each step.
    let (direct, composed) = rayon::join(
        || {
            (0..d.n - 1)
                .into_par_iter()
                .map(|i| {
                    let mut g = vec![T::zero(); 2 * fld];
                    let (pw, sm) = g.split_at_mut(fld);
                    warp_adjoint(
                        d,
                        Term { src: frame(i), step: Step { a: field(i + 1), b: field(i) }, target: frame(i + 1) },
                        gp,
                        None,
                        pw,
                        None,
                    );
                    warp_adjoint(
                        d,
                        Term { src: frame(0), step: Step { a: field(i + 1), b: field(0) }, target: frame(i + 1) },
                        gs,
                        None,
                        sm,
                        None,
                    );
                    g
                })
                .collect::<Vec<_>>()
        },
        || {
            let computed;
            let gs_chain = match kept {
                Some(g) => g,
                None => {
                    computed = chain(d, frames, fields).0;
                    &computed[..]
                }
            };
            let mut steps = vec![T::zero(); (d.n - 1) * fld];
            // λ: the gradient with respect to g_{i+1} carried back from the later steps.
            let mut carried = vec![T::zero(); img];
            for i in (0..d.n - 1).rev() {
                let step = Step { a: field(i + 1), b: field(i) };
                let src = if i == 0 { frame(0) } else { &gs_chain[(i - 1) * img..][..img] };
                let mut next = vec![T::zero(); if i == 0 { 0 } else { img }];
                let back = if i == 0 { None } else { Some(next.as_mut_slice()) };
                warp_adjoint(d, Term { src, step, target: frame(i + 1) }, gc, Some(&carried), &mut steps[i * fld..][..fld], back);
                carried = next;
            }
            steps
        },
    );
    let mut out = vec![T::zero(); d.n * fld];
    for (i, g) in direct.iter().enumerate() {
        let (pw, sm) = g.split_at(fld);
        let cs = &composed[i * fld..][..fld];
        for k in 0..fld {
            let step = pw[k] + cs[k];
            out[(i + 1) * fld + k] = out[(i + 1) * fld + k] + step + sm[k];
            out[i * fld + k] = out[i * fld + k] - step;
            out[k] = out[k] - sm[k];
        }
    }
    out
}

impl CustomOp2 for WarpLossOp {
    fn name(&self) -> &'static str {
        "warp-loss"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = dims(l1.shape(), l2.shape())?;
        let out = match (s1, s2) {
            (CpuStorage::F32(a), CpuStorage::F32(f)) => {
                let (terms, gs) = forward(d, cpu_slice(a, l1, "warp loss")?, cpu_slice(f, l2, "warp loss")?);
                *self.chain32.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))? = Some(gs);
                CpuStorage::F32(terms.map(|v| v as f32).to_vec())
            }
            (CpuStorage::F64(a), CpuStorage::F64(f)) => {
                let (terms, gs) = forward(d, cpu_slice(a, l1, "warp loss")?, cpu_slice(f, l2, "warp loss")?);
                *self.chain64.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))? = Some(gs);
                CpuStorage::F64(terms.to_vec())
            }
            _ => candle_core::bail!("warp loss: frames and fields must both be f32 or both f64"),
        };
        Ok((out, Shape::from(3)))
    }

    fn bwd(&self, frames: &Tensor, fields: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let d = dims(frames.shape(), fields.shape())?;
        let g = match frames.dtype() {
            DType::F32 => {
                let gr: Vec<f32> = grad.to_vec1()?;
                let kept = self.chain32.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))?;
                let out = with_f32(frames, |frames| {
                    with_f32(fields, |fields| backward(d, frames, fields, [gr[0], gr[1], gr[2]], kept.as_deref()))
                })??;
                Tensor::from_vec(out, fields.shape(), fields.device())?
            }
            _ => {
                let gr: Vec<f64> = grad.to_vec1()?;
                let kept = self.chain64.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))?;
                let out = backward(
                    d,
                    &frames.flatten_all()?.to_vec1::<f64>()?,
                    &fields.flatten_all()?.to_vec1::<f64>()?,
                    [gr[0], gr[1], gr[2]],
                    kept.as_deref(),
                );
                Tensor::from_vec(out, fields.shape(), fields.device())?
            }
        };
        Ok((None, Some(g)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::train::loss::warp_loss_graph;
    use candle_core::{Device, Var};

    /// Frames with flat regions (exact zeros of the residual, where `abs` has no derivative)
    /// and texture; fields that push samples past every border.
    fn case(n: usize, c: usize, h: usize, w: usize, dtype: DType) -> Result<(Tensor, Var)> {
        let dev = Device::Cpu;
        let px: Vec<f64> =
            (0..n * c * h * w).map(|k| if (k / w).is_multiple_of(3) { 0.5 } else { ((k * 37 + 11) % 101) as f64 / 101.0 }).collect();
        let fl: Vec<f64> = (0..n * 2 * h * w).map(|k| ((k * 53 + 7) % 89) as f64 / 89.0 * 6.0 - 3.0 + 0.0137).collect();
        let frames = Tensor::from_vec(px, (n, c, h, w), &dev)?.to_dtype(dtype)?;
        let fields = Var::from_tensor(&Tensor::from_vec(fl, (n, 2, h, w), &dev)?.to_dtype(dtype)?)?;
        Ok((frames, fields))
    }

    fn terms(t: &crate::model::train::loss::LossTerms) -> Result<Vec<f64>> {
        [&t.pairwise, &t.summed, &t.composed].iter().map(|v| v.to_dtype(DType::F64)?.to_scalar::<f64>()).collect()
    }

    /// Values and field gradients of the op equal the tensor-op graph's, for a weighted sum of
    /// the three terms (so that each term's gradient is checked), in f64 and in f32.
    #[test]
    fn op_matches_the_graph_values_and_gradients() -> Result<()> {
        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 2e-5)] {
            for (n, c, h, w) in [(2, 1, 2, 2), (5, 3, 7, 9), (4, 2, 6, 5)] {
                let (frames, fields) = case(n, c, h, w, dtype)?;
                let graph = warp_loss_graph(&frames, fields.as_tensor())?;
                let op = crate::model::train::loss::warp_loss(&frames, fields.as_tensor())?;
                for (a, b) in terms(&graph)?.iter().zip(terms(&op)?) {
                    assert!((a - b).abs() < tol * a.abs().max(1.0), "{dtype:?} {n}x{c}x{h}x{w}: term {a} vs {b}");
                }
                let weigh = |t: &crate::model::train::loss::LossTerms| -> Result<Tensor> {
                    (&t.pairwise * 0.7)? + (&t.summed * 1.9)? + (&t.composed * 3.1)?
                };
                let ga = weigh(&graph)?.backward()?;
                let gb = weigh(&op)?.backward()?;
                let (x, y) = (ga.get(fields.as_tensor()).expect("graph grad"), gb.get(fields.as_tensor()).expect("op grad"));
                let scale = x.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                let diff = (x - y)?.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                assert!(diff <= tol * scale.max(1e-3) * 10.0, "{dtype:?} {n}x{c}x{h}x{w}: gradients differ by {diff} (scale {scale})");
                assert!(gb.get(&frames).is_none(), "frames are data");
            }
        }
        Ok(())
    }

    /// The field gradient of the total is the finite difference of the op's own value.
    #[test]
    fn gradient_matches_finite_differences() -> Result<()> {
        let (frames, fields) = case(4, 2, 5, 6, DType::F64)?;
        let total = |f: &Tensor| -> Result<f64> { warp_loss_terms(&frames, f)?.sum_all()?.to_scalar::<f64>() };
        let g: Vec<f64> = warp_loss_terms(&frames, fields.as_tensor())?
            .sum_all()?
            .backward()?
            .get(fields.as_tensor())
            .expect("grad")
            .flatten_all()?
            .to_vec1()?;
        let base: Vec<f64> = fields.as_tensor().flatten_all()?.to_vec1()?;
        let eps = 1e-6;
        let mut checked = 0;
        for k in (0..base.len()).step_by(7) {
            let at = |e: f64| -> Result<f64> {
                let mut v = base.clone();
                v[k] += e;
                total(&Tensor::from_vec(v, fields.shape(), &Device::Cpu)?)
            };
            let fd = (at(eps)? - at(-eps)?) / (2.0 * eps);
            // A kink (a residual crossing 0 or a sample crossing a pixel) inside ±ε: skip.
            let (l, r) = ((at(0.0)? - at(-eps)?) / eps, (at(eps)? - at(0.0)?) / eps);
            if (l - r).abs() > 1e-6 {
                continue;
            }
            assert!((fd - g[k]).abs() < 1e-7, "component {k}: {} vs {fd}", g[k]);
            checked += 1;
        }
        assert!(checked > 20, "only {checked} smooth components checked");
        Ok(())
    }

    #[test]
    fn mismatched_or_too_small_inputs_are_refused() -> Result<()> {
        let (frames, fields) = case(3, 1, 4, 4, DType::F32)?;
        assert!(warp_loss_terms(&frames.narrow(0, 0, 2)?, fields.as_tensor()).is_err());
        assert!(warp_loss_terms(&frames.narrow(0, 0, 1)?, &fields.as_tensor().narrow(0, 0, 1)?).is_err());
        Ok(())
    }
}
