//! Forward splatting of the keys' flows to the in-between on the GPU (`shaders/splat.wgsl`), the
//! twin of [`crate::inbetween::flow::splatted_flows`] (straight paths) and
//! [`crate::inbetween::flow::curved_splatted_flows`] (curved ones). The sums are compare-and-swap
//! float adds, so they agree with the CPU's to f32 rounding (the order of the terms differs).

use bytemuck::{Pod, Zeroable};

use super::compute::{buffer, encoder, submit_and_read, upload, Kernels};
use super::{groups, GpuError};

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Params {
    /// h, w, unused ×2.
    dims: [u32; 4],
    /// Where a pixel lands: (A's F, A's D, B's F, B's D) coefficients.
    mv: [f32; 4],
    /// What it says of F_t→0, likewise.
    to0: [f32; 4],
    /// What it says of F_t→1.
    to1: [f32; 4],
    /// The prior of F_t→0 from (F₀₁, F₁₀, D_A, D_B).
    p0: [f32; 4],
    /// The prior of F_t→1.
    p1: [f32; 4],
}

/// The splat pipelines (accumulate, combine), built once per device.
#[derive(Debug)]
pub struct SplatPipeline {
    kernels: Kernels,
    accumulate: wgpu::ComputePipeline,
    combine: wgpu::ComputePipeline,
}

/// A segment's flows between the keys and their match weights, in GPU buffers.
#[derive(Debug)]
pub struct GpuSplatKeys {
    flows: wgpu::Buffer,
    weights: wgpu::Buffer,
    hw: (usize, usize),
}

impl GpuSplatKeys {
    /// Uploads F₀₁, F₁₀ (`2 × h × w` each) and W₀₁, W₁₀ (`h × w`).
    ///
    /// # Errors
    /// [`GpuError::Input`] for lengths that do not match.
    pub fn new(
        device: &wgpu::Device,
        (f01, f10): (&[f32], &[f32]),
        (w01, w10): (&[f32], &[f32]),
        hw: (usize, usize),
    ) -> Result<Self, GpuError> {
        let n = hw.0 * hw.1;
        if n == 0 || f01.len() != 2 * n || f10.len() != 2 * n || w01.len() != n || w10.len() != n {
            return Err(GpuError::Input(format!("splat: flows or weights do not match {}×{}", hw.0, hw.1)));
        }
        let flows = upload(device, "chad splat flows", &[f01, f10].concat());
        let weights = upload(device, "chad splat weights", &[w01, w10].concat());
        Ok(Self { flows, weights, hw })
    }
}

impl SplatPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let kernels = Kernels::new(device, "chad splat", include_str!("../../shaders/splat.wgsl"), 3, 2);
        let (accumulate, combine) = (kernels.pipeline(device, "accumulate"), kernels.pipeline(device, "combine"));
        Self { kernels, accumulate, combine }
    }

    /// The in-between's flows (F_t→0, F_t→1) at `t`: [`splatted_flows`](crate::inbetween::flow::splatted_flows)
    /// without `curved`, [`curved_splatted_flows`](crate::inbetween::flow::curved_splatted_flows) with the
    /// pixels' displacements `curved = (d_A, d_B)`.
    ///
    /// # Errors
    /// [`GpuError::Input`] for displacements of the wrong length; a failed read-back.
    pub fn flows(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        keys: &GpuSplatKeys,
        curved: Option<(&[f32], &[f32])>,
        t: f32,
    ) -> Result<(Vec<f32>, Vec<f32>), GpuError> {
        let n = keys.hw.0 * keys.hw.1;
        let out = self.flows_to_buffer(device, queue, keys, curved, t)?;
        let mut both = submit_and_read(device, queue, encoder(device, "chad splat read-back"), &[(&out, 4 * n)])?.remove(0);
        let ft1 = both.split_off(2 * n);
        Ok((both, ft1))
    }

    /// [`SplatPipeline::flows`] left on the GPU (submitted): a new buffer of F_t→0 (2 planes) then F_t→1.
    ///
    /// # Errors
    /// [`GpuError::Input`] for displacements of the wrong length.
    pub fn flows_to_buffer(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        keys: &GpuSplatKeys,
        curved: Option<(&[f32], &[f32])>,
        t: f32,
    ) -> Result<wgpu::Buffer, GpuError> {
        let (h, w) = keys.hw;
        let n = h * w;
        let s = 1.0 - t;
        let dims = [h as u32, w as u32, 0, 0];
        let (params, disp) = match curved {
            None => {
                let params = Params {
                    dims,
                    mv: [t, 0.0, s, 0.0],
                    to0: [-t, 0.0, t, 0.0],
                    to1: [s, 0.0, -s, 0.0],
                    p0: [-s * t, t * t, 0.0, 0.0],
                    p1: [s * s, -t * s, 0.0, 0.0],
                };
                (params, None)
            }
            Some((da, db)) => {
                if da.len() != 2 * n || db.len() != 2 * n {
                    return Err(GpuError::Input(format!("splat: displacements do not match {h}×{w}")));
                }
                let params = Params {
                    dims,
                    mv: [0.0, 1.0, 0.0, 1.0],
                    to0: [0.0, -1.0, 1.0, -1.0],
                    to1: [1.0, -1.0, 0.0, -1.0],
                    p0: [0.0, t, -s, -t],
                    p1: [s, 0.0, -s, -t],
                };
                (params, Some(upload(device, "chad splat displacements", &[da, db].concat())))
            }
        };
        let disp = disp.as_ref().unwrap_or(&keys.flows);
        let acc = buffer(device, "chad splat sums", 2 * 5 * n);
        let out = buffer(device, "chad splat flows to the keys", 4 * n);
        let mut enc = encoder(device, "chad splat");
        let bufs = [&keys.flows, disp, &keys.weights, &acc, &out];
        self.kernels.dispatch(device, &mut enc, (&self.accumulate, &params), &bufs, (groups(w, 16), groups(h, 16), 2));
        self.kernels.dispatch(device, &mut enc, (&self.combine, &params), &bufs, (groups(w, 16), groups(h, 16), 1));
        queue.submit([enc.finish()]);
        Ok(out)
    }
}
