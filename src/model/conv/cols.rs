//! im2col and its adjoint for 3×3 "same" convolutions on channel-major `(C, B, H, W)` tensors,
//! as custom ops with plain loops (each the other's backward pass).

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

use crate::model::cpu_slice;

/// The nine shifted copies of a channel-major `x` `(C, B, H, W)`, zero padded:
/// `(9C, B·H·W)`, row `s·C + c` for shift `s = 3·ky + kx`.
///
/// A custom op with plain loops: built from candle ops (pads, narrows, a concatenation, or
/// one `index_select`) the gather and its backward cost several times the matrix product they
/// feed, almost all of it in allocation and scalar strided copies.
pub fn im2col3x3(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Im2Col)
}

/// Sums `cols` `(9C, B·H·W)` back onto `(C, B, H, W)`: the adjoint of [`im2col3x3`].
pub fn col2im3x3(cols: &Tensor, shape: (usize, usize, usize, usize)) -> Result<Tensor> {
    cols.contiguous()?.apply_op1(Col2Im { shape })
}

struct Im2Col;
struct Col2Im {
    shape: (usize, usize, usize, usize),
}

/// Visits every run of the 3×3 im2col: `f(column-matrix start, source start, length)`, where
/// the `length` entries from each start correspond one to one (a row of one tap, clipped to the
/// image), so the callers' inner loops are plain slice copies and sums that vectorise.
fn for_each_tap(c: usize, b: usize, h: usize, w: usize, mut f: impl FnMut(usize, usize, usize)) {
    let plane = b * h * w;
    for ky in 0..3 {
        for kx in 0..3 {
            let s = 3 * ky + kx;
            // Output columns j whose source column j + kx − 1 lies inside the row.
            let (j0, j1) = (usize::from(kx == 0), if kx == 2 { w - 1 } else { w });
            if j1 <= j0 {
                continue;
            }
            for ch in 0..c {
                let row = (s * c + ch) * plane;
                for bi in 0..b {
                    let src_plane = (ch * b + bi) * h * w;
                    for i in 0..h {
                        let si = (i + ky).wrapping_sub(1);
                        if si < h {
                            f(row + (bi * h + i) * w + j0, src_plane + si * w + j0 + kx - 1, j1 - j0);
                        }
                    }
                }
            }
        }
    }
}

/// im2col of `x` `(C, B, H, W)` on plain slices: `(9C, B·H·W)`.
pub(super) fn im2col<T: Copy + Default>(x: &[T], c: usize, b: usize, h: usize, w: usize) -> Vec<T> {
    let mut out = vec![T::default(); 9 * c * b * h * w];
    for_each_tap(c, b, h, w, |o, i, n| out[o..o + n].copy_from_slice(&x[i..i + n]));
    out
}

/// col2im of `cols` `(9C, B·H·W)` on plain slices: `(C, B, H, W)`.
pub(super) fn col2im<T: Copy + Default + std::ops::AddAssign>(cols: &[T], c: usize, b: usize, h: usize, w: usize) -> Vec<T> {
    let mut out = vec![T::default(); c * b * h * w];
    for_each_tap(c, b, h, w, |o, i, n| {
        for (d, v) in out[i..i + n].iter_mut().zip(&cols[o..o + n]) {
            *d += *v;
        }
    });
    out
}

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "im2col3x3"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (c, b, h, w) = layout.shape().dims4()?;
        let out_shape = Shape::from((9 * c, b * h * w));
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(im2col(cpu_slice(v, layout, "im2col")?, c, b, h, w)),
            CpuStorage::F64(v) => CpuStorage::F64(im2col(cpu_slice(v, layout, "im2col")?, c, b, h, w)),
            _ => candle_core::bail!("im2col: only f32 and f64 are supported"),
        };
        Ok((out, out_shape))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(col2im3x3(grad_res, arg.dims4()?)?))
    }
}

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "col2im3x3"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (c, b, h, w) = self.shape;
        if layout.shape().dims() != [9 * c, b * h * w] {
            candle_core::bail!("col2im: columns {:?} do not match {:?}", layout.shape().dims(), self.shape);
        }
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(col2im(cpu_slice(v, layout, "col2im")?, c, b, h, w)),
            CpuStorage::F64(v) => CpuStorage::F64(col2im(cpu_slice(v, layout, "col2im")?, c, b, h, w)),
            _ => candle_core::bail!("col2im: only f32 and f64 are supported"),
        };
        Ok((out, Shape::from(self.shape)))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(im2col3x3(grad_res)?))
    }
}
