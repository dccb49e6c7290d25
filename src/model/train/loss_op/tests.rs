//! The warp loss op against the tensor-op graph, finite differences and bad input.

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
/// the three terms (so that each term's gradient is checked), in f64 and in f32. In pools of
/// one, two and three threads, so that the 26-row case runs the composed chain's backward in
/// one band, in two of 13 rows and in three of 9, 9 and 8.
#[test]
fn op_matches_the_graph_values_and_gradients() -> Result<()> {
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(candle_core::Error::wrap)?;
        pool.install(matches_the_graph)?;
    }
    Ok(())
}

fn matches_the_graph() -> Result<()> {
    for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 2e-5)] {
        for (n, c, h, w) in [(2, 1, 2, 2), (5, 3, 7, 9), (4, 2, 6, 5), (4, 3, 26, 12)] {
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

/// The backward pass from what the forward pass kept equals the backward pass that computes
/// it all again (nothing kept, or the chain kept without the direct terms' gradients, as a
/// forward pass on untracked fields keeps it), bit for bit: the same passes in the same order.
#[test]
fn kept_and_recomputed_gradients_agree() -> Result<()> {
    let (frames, fields) = case(5, 3, 19, 11, DType::F32)?;
    let d = dims(frames.shape(), fields.shape())?;
    let (px, fl): (Vec<f32>, Vec<f32>) = (frames.flatten_all()?.to_vec1()?, fields.as_tensor().flatten_all()?.to_vec1()?);
    let grad = [0.7f32, 1.9, 3.1];
    let (terms, kept) = passes::forward(d, &px, &fl, true);
    let (untracked, bare) = passes::forward(d, &px, &fl, false);
    assert!(kept.direct.is_some() && bare.direct.is_none());
    assert_eq!(terms.map(f64::to_bits), untracked.map(f64::to_bits), "the terms do not depend on the kept gradients");
    let bits = |v: Vec<f32>| v.into_iter().map(f32::to_bits).collect::<Vec<_>>();
    let want = bits(passes::backward(d, &px, &fl, grad, None));
    assert_eq!(bits(passes::backward(d, &px, &fl, grad, Some(&kept))), want);
    assert_eq!(bits(passes::backward(d, &px, &fl, grad, Some(&bare))), want);
    Ok(())
}
