use super::*;
use candle_core::{DType, Device, Var};

/// Our layout from candle's kernel `(O, C, 3, 3)`: column `s·C + c` ← `kernel[o, c, ky, kx]`,
/// `s = 3ky + kx`.
fn ours(k: &Tensor) -> Result<Tensor> {
    let (o, c, _, _) = k.dims4()?;
    k.permute((0, 2, 3, 1))?.reshape((o, 9 * c))
}

fn max_diff(a: &Tensor, b: &Tensor) -> Result<f64> {
    (a - b)?.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()
}

/// Forward and both gradients agree with candle's own `conv2d` on random data.
#[test]
fn matches_candle_conv2d_and_its_gradients() -> Result<()> {
    let dev = Device::Cpu;
    let (b, c, o, h, w) = (2, 3, 4, 5, 6);
    let x = Var::from_tensor(&Tensor::randn(0f64, 1.0, (b, c, h, w), &dev)?)?;
    let k = Var::from_tensor(&Tensor::randn(0f64, 1.0, (o, c, 3, 3), &dev)?)?;
    let bias = Tensor::randn(0f64, 1.0, o, &dev)?;
    let reference = x.as_tensor().conv2d(k.as_tensor(), 1, 1, 1, 1)?.broadcast_add(&bias.reshape((1, o, 1, 1))?)?;
    let conv = Conv3x3 { weight: ours(k.as_tensor())?, bias, in_channels: c };
    let out = conv.forward(&x.as_tensor().transpose(0, 1)?.contiguous()?)?.transpose(0, 1)?;
    let diff = max_diff(&out, &reference)?;
    assert!(diff < 1e-10, "forward differs by {diff}");
    let wts = Tensor::randn(0f64, 1.0, out.shape(), &dev)?;
    let g_ref = reference.mul(&wts)?.sum_all()?.backward()?;
    let g_ours = out.mul(&wts)?.sum_all()?.backward()?;
    for var in [&x, &k] {
        let a = g_ref.get(var.as_tensor()).expect("reference grad");
        let b = g_ours.get(var.as_tensor()).expect("our grad");
        let d = max_diff(a, b)?;
        assert!(d < 1e-9, "gradient differs by {d}");
    }
    Ok(())
}

/// The layer with bias and LeakyReLU equals candle's `conv2d`, `broadcast_add` and
/// `candle_nn::ops::leaky_relu`, in value and in the gradients of the input, the kernel and the
/// bias, in f64 and f32, for layers that widen and that narrow (10 → 1 has 9·O < C: the other
/// orientation of the weight gradient's product).
#[test]
fn leaky_layer_matches_the_tensor_ops() -> Result<()> {
    let dev = Device::Cpu;
    for dtype in [DType::F64, DType::F32] {
        for (c, o) in [(5, 2), (2, 7), (10, 1)] {
            let (b, h, w) = (3, 4, 7);
            let x = Var::from_tensor(&Tensor::randn(0f64, 1.0, (b, c, h, w), &dev)?.to_dtype(dtype)?)?;
            let k = Var::from_tensor(&Tensor::randn(0f64, 1.0, (o, c, 3, 3), &dev)?.to_dtype(dtype)?)?;
            let bias = Var::from_tensor(&Tensor::randn(0f64, 1.0, o, &dev)?.to_dtype(dtype)?)?;
            let pre = x.as_tensor().conv2d(k.as_tensor(), 1, 1, 1, 1)?.broadcast_add(&bias.as_tensor().reshape((1, o, 1, 1))?)?;
            let reference = candle_nn::ops::leaky_relu(&pre, 0.2)?;
            let conv = Conv3x3 { weight: ours(k.as_tensor())?, bias: bias.as_tensor().clone(), in_channels: c };
            let out = conv.forward_leaky(&x.as_tensor().transpose(0, 1)?.contiguous()?, 0.2)?.transpose(0, 1)?;
            let tol = if dtype == DType::F64 { 1e-10 } else { 1e-4 };
            let d = max_diff(&out, &reference)?;
            assert!(d < tol, "{dtype:?} {c}->{o}: forward differs by {d}");
            let wts = Tensor::randn(0f64, 1.0, out.shape(), &dev)?.to_dtype(dtype)?;
            let g_ref = reference.mul(&wts)?.sum_all()?.backward()?;
            let g_ours = out.mul(&wts)?.sum_all()?.backward()?;
            for (name, var) in [("input", &x), ("kernel", &k), ("bias", &bias)] {
                let a = g_ref.get(var.as_tensor()).expect("reference grad");
                let b = g_ours.get(var.as_tensor()).expect("our grad");
                let scale = a.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?.max(1.0);
                let d = max_diff(a, b)?;
                assert!(d < tol * scale, "{dtype:?} {c}->{o}: {name} gradient differs by {d}");
            }
        }
    }
    Ok(())
}

/// At a pre-activation of exactly 0 the derivative is 1 (candle's `maximum` + `minimum`
/// composition would split the tie, (1 + slope) / 2): with a zero input each output channel
/// is its bias, so the bias gradient is the cotangents' sum, times the slope where negative.
#[test]
fn the_derivative_at_zero_is_one() -> Result<()> {
    let dev = Device::Cpu;
    let (c, b, h, w) = (2, 2, 3, 3);
    let bias = Var::from_tensor(&Tensor::new(&[0f64, 0.5, -0.5], &dev)?)?;
    let conv = Conv3x3 { weight: Tensor::randn(0f64, 1.0, (3, 9 * c), &dev)?, bias: bias.as_tensor().clone(), in_channels: c };
    let out = conv.forward_leaky(&Tensor::zeros((c, b, h, w), DType::F64, &dev)?, 0.2)?;
    let want_out: Vec<f64> = [0.0, 0.5, -0.1].iter().flat_map(|&v| std::iter::repeat_n(v, b * h * w)).collect();
    assert_eq!(out.flatten_all()?.to_vec1::<f64>()?, want_out);
    let g = Tensor::randn(0f64, 1.0, (3, b, h, w), &dev)?;
    let grads = out.mul(&g)?.sum_all()?.backward()?;
    let got = grads.get(bias.as_tensor()).expect("bias grad").to_vec1::<f64>()?;
    let sums = g.sum((1, 2, 3))?.to_vec1::<f64>()?;
    for (i, factor) in [1.0, 1.0, 0.2].into_iter().enumerate() {
        assert!((got[i] - factor * sums[i]).abs() < 1e-12, "channel {i}: {} vs {}", got[i], factor * sums[i]);
    }
    Ok(())
}

/// A slope that would lose the output's sign (0, negative, NaN) is refused.
#[test]
fn a_non_positive_slope_is_refused() -> Result<()> {
    let dev = Device::Cpu;
    let conv = Conv3x3 { weight: Tensor::zeros((1, 9), DType::F32, &dev)?, bias: Tensor::zeros(1, DType::F32, &dev)?, in_channels: 1 };
    let x = Tensor::zeros((1, 1, 2, 2), DType::F32, &dev)?;
    for slope in [0.0, -0.2, f64::NAN] {
        let err = conv.forward_leaky(&x, slope).expect_err("accepted");
        assert!(err.to_string().contains("slope must be positive"), "{err}");
    }
    Ok(())
}

/// col2im is im2col's adjoint, ⟨im2col(x), y⟩ = ⟨x, col2im(y)⟩, and autograd through it
/// gives im2col of the cotangent.
#[test]
fn col2im_is_the_adjoint_of_im2col() -> Result<()> {
    let dev = Device::Cpu;
    let (c, b, h, w) = (3, 2, 4, 5);
    let x = Tensor::randn(0f64, 1.0, (c, b, h, w), &dev)?;
    let y = Var::from_tensor(&Tensor::randn(0f64, 1.0, (9 * c, b * h * w), &dev)?)?;
    let lhs = im2col3x3(&x)?.mul(y.as_tensor())?.sum_all()?.to_scalar::<f64>()?;
    let back = col2im3x3(y.as_tensor(), (c, b, h, w))?;
    let rhs = x.mul(&back)?.sum_all()?.to_scalar::<f64>()?;
    assert!((lhs - rhs).abs() < 1e-9 * lhs.abs().max(1.0), "{lhs} vs {rhs}");
    let grads = back.mul(&x)?.sum_all()?.backward()?;
    let d = max_diff(grads.get(y.as_tensor()).expect("grad"), &im2col3x3(&x)?)?;
    assert!(d < 1e-12, "autograd through col2im differs from im2col by {d}");
    Ok(())
}

/// The weight gradient's product over the pixels, cut into blocks made side by side and summed,
/// is the plain product `a · bᵀ`, with the result's rows on either side (few rows and many).
#[test]
fn the_product_over_pixels_in_blocks_is_the_whole_product() -> Result<()> {
    let dev = Device::Cpu;
    for (m, c) in [(36, 8), (8, 36)] {
        let n = 1001;
        let a = Tensor::randn(0f64, 1.0, (m, n), &dev)?;
        let b = Tensor::randn(0f64, 1.0, (c, n), &dev)?;
        let whole = a.matmul(&b.t()?)?;
        for blocks in [1, 2, 3, 7] {
            let got = super::layer::over_pixels_in(&a, &b, blocks)?;
            assert_eq!(got.dims(), &[m, c]);
            let diff = max_diff(&got, &whole)?;
            assert!(diff < 1e-10, "{m}×{c} in {blocks} blocks differs by {diff}");
        }
    }
    Ok(())
}
