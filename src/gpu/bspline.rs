//! Cubic B-spline interpolation on the GPU (`shaders/bspline.wgsl`), the twin of
//! [`crate::image_buf::Bspline`]: the prefilter once per image (a key, once per segment), its
//! coefficients kept in a GPU buffer, then one sampling kernel per field.

use bytemuck::{Pod, Zeroable};

use super::compute::{buffer, encoder, submit_and_read, upload, Kernels};
use super::{groups, GpuError};
use crate::image_buf::PlanarRef;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Params {
    /// c, h, w, flags (bit 0: clamp to [0, 1]).
    dims: [u32; 4],
    /// First output plane, unused ×3.
    planes: [u32; 4],
}

/// The B-spline pipelines (prefilter rows, prefilter columns, sampling), built once per device.
#[derive(Debug)]
pub struct BsplinePipeline {
    kernels: Kernels,
    rows: wgpu::ComputePipeline,
    cols: wgpu::ComputePipeline,
    sample: wgpu::ComputePipeline,
    dummy: wgpu::Buffer,
}

/// An image's B-spline coefficients in a GPU buffer (`c × h × w`).
#[derive(Debug)]
pub struct GpuBspline {
    pub(crate) coeffs: wgpu::Buffer,
    pub(crate) chw: (usize, usize, usize),
}

impl BsplinePipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let kernels = Kernels::new(device, "chad bspline", include_str!("../../shaders/bspline.wgsl"), 2, 1);
        let (rows, cols, sample) =
            (kernels.pipeline(device, "prefilter_rows"), kernels.pipeline(device, "prefilter_cols"), kernels.pipeline(device, "sample"));
        let dummy = buffer(device, "chad bspline unused", 1);
        Self { kernels, rows, cols, sample, dummy }
    }

    /// Records the prefilter of the `c × h × w` image in `image` from plane `first_plane` on (left
    /// as it is) into a new coefficient buffer.
    pub(crate) fn prefilter_buffer(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (image, first_plane): (&wgpu::Buffer, usize),
        (c, h, w): (usize, usize, usize),
    ) -> GpuBspline {
        let coeffs = buffer(device, "chad bspline coefficients", c * h * w);
        enc.copy_buffer_to_buffer(image, (first_plane * h * w * 4) as u64, &coeffs, 0, (c * h * w * 4) as u64);
        let params = Params { dims: [c as u32, h as u32, w as u32, 0], planes: [0; 4] };
        let bufs = [&self.dummy, &self.dummy, &coeffs];
        self.kernels.dispatch(device, enc, (&self.rows, &params), &bufs, (groups(h, 64), c as u32, 1));
        self.kernels.dispatch(device, enc, (&self.cols, &params), &bufs, (groups(w, 64), c as u32, 1));
        GpuBspline { coeffs, chw: (c, h, w) }
    }

    /// Uploads a planar image and prefilters it (submitted, not waited for).
    pub fn prefilter(&self, device: &wgpu::Device, queue: &wgpu::Queue, image: PlanarRef<'_>) -> GpuBspline {
        let src = upload(device, "chad bspline image", image.data());
        let mut enc = encoder(device, "chad bspline prefilter");
        let out = self.prefilter_buffer(device, &mut enc, (&src, 0), (image.c(), image.h(), image.w()));
        queue.submit([enc.finish()]);
        out
    }

    /// Records the sampling of `spline` at p + field(p) (`field`: `2 × h × w` on the GPU) into
    /// `out` from plane `first_plane` on, clamped to [0, 1] when `clamp`.
    pub(crate) fn sample_into(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        spline: &GpuBspline,
        field: &wgpu::Buffer,
        (out, first_plane): (&wgpu::Buffer, usize),
        clamp: bool,
    ) {
        let (c, h, w) = spline.chw;
        let params = Params { dims: [c as u32, h as u32, w as u32, u32::from(clamp)], planes: [first_plane as u32, 0, 0, 0] };
        self.kernels.dispatch(device, enc, (&self.sample, &params), &[&spline.coeffs, field, out], (groups(w, 16), groups(h, 16), 1));
    }

    /// [`crate::image_buf::Bspline::warp`] on the GPU, read back (`c × h × w`), clamped to [0, 1]
    /// when `clamp`.
    ///
    /// # Errors
    /// [`GpuError::Input`] for a field of the wrong length; a failed read-back.
    pub fn warp(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        spline: &GpuBspline,
        field: &[f32],
        clamp: bool,
    ) -> Result<Vec<f32>, GpuError> {
        let (c, h, w) = spline.chw;
        if field.len() != 2 * h * w || h == 0 || w == 0 {
            return Err(GpuError::Input(format!("bspline: field has {} values for {h}×{w}", field.len())));
        }
        let field = upload(device, "chad bspline field", field);
        let out = buffer(device, "chad bspline samples", c * h * w);
        let mut enc = encoder(device, "chad bspline sample");
        self.sample_into(device, &mut enc, spline, &field, (&out, 0), clamp);
        Ok(submit_and_read(device, queue, enc, &[(&out, c * h * w)])?.remove(0))
    }
}
