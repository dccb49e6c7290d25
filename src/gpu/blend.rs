//! The λ re-blend of the screened-Poisson blend (`shaders/blend.wgsl`): a per-frequency blend of the kept
//! spectra and a separable inverse DCT — for sides that are powers of two up to 256 (the models' 128² and 256²)
//! a fast transform, an N-point inverse FFT per pair of rows and per pair of columns (three dispatches with the
//! texture write); for other sizes two matrix products with precomputed DCT-III bases.
//!
//! The forward transforms run once per frame on the CPU ([`BlendPlan::forward`]); the spectra are
//! uploaded as `f32` and stay on the GPU in a [`GpuBlendFrame`], so a λ change costs three small dispatches.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::warp::{storage_entry, uniform_entry};
use super::{groups, map_and_read, read_buffer, GpuError};
use crate::synth::blend::BlendPlan;

/// Texture format of [`GpuBlendFrame::texture`].
pub const BLEND_TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct BlendParams {
    c: u32,
    h: u32,
    w: u32,
    lambda_inf: u32,
    lambda: f32,
    log_h: u32,
    log_w: u32,
    _pad: u32,
}

/// The compute pipelines of the re-blend, built once per device: the fast transform's three (blend + rows,
/// columns, texture write) and the matrix products' three (blend, rows, columns + texture write).
#[derive(Debug)]
pub struct BlendPipeline {
    layout: wgpu::BindGroupLayout,
    rows_fft: wgpu::ComputePipeline,
    cols_fft: wgpu::ComputePipeline,
    pack: wgpu::ComputePipeline,
    blend: wgpu::ComputePipeline,
    rows: wgpu::ComputePipeline,
    cols: wgpu::ComputePipeline,
}

impl BlendPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("chad blend shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/blend.wgsl").into()),
        });
        let texture_entry = wgpu::BindGroupLayoutEntry {
            binding: 8,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::StorageTexture {
                access: wgpu::StorageTextureAccess::WriteOnly,
                format: BLEND_TEXTURE_FORMAT,
                view_dimension: wgpu::TextureViewDimension::D2,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("chad blend bind group layout"),
            entries: &[
                uniform_entry(0),
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, true),
                storage_entry(4, true),
                storage_entry(5, false),
                storage_entry(6, false),
                storage_entry(7, false),
                texture_entry,
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("chad blend pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let make = |entry: &str, label: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Self {
            rows_fft: make("rows_fft", "chad blend fast inverse-DCT rows pipeline"),
            cols_fft: make("cols_fft", "chad blend fast inverse-DCT columns pipeline"),
            pack: make("pack", "chad blend texture pipeline"),
            blend: make("blend", "chad blend per-frequency pipeline"),
            rows: make("rows", "chad blend inverse-DCT rows pipeline"),
            cols: make("cols", "chad blend inverse-DCT columns pipeline"),
            layout,
        }
    }
}

/// Checks the sizes [`GpuBlendFrame::new`] and the CPU fallback need.
pub(crate) fn check_sizes(source: &[f32], target: &[f32], c: usize, hw: (usize, usize)) -> Result<(), GpuError> {
    let (h, w) = hw;
    if c == 0 || h == 0 || w == 0 {
        return Err(GpuError::Input(format!("blend: empty image {c}×{h}×{w}")));
    }
    if source.len() != c * h * w || target.len() != c * h * w {
        return Err(GpuError::Input(format!("blend: source/target have {}/{} values, expected {c}×{h}×{w}", source.len(), target.len())));
    }
    Ok(())
}

/// `B[n * N + k] = (2 / N) · (k = 0 ? ½ : cos(π k (n + ½) / N))`: rustdct's unnormalised DCT-III as a matrix, with
/// the inverse's `2 / N` share of the `4 / (h w)` scale folded in.
fn dct3_basis(n: usize) -> Vec<f32> {
    let scale = 2.0 / n as f64;
    (0..n * n)
        .map(|p| {
            let (i, k) = (p / n, p % n);
            let v = if k == 0 { 0.5 } else { (std::f64::consts::PI * k as f64 * (i as f64 + 0.5) / n as f64).cos() };
            (scale * v) as f32
        })
        .collect()
}

/// Largest side the fast transform handles (each invocation's share of the 16 KiB of workgroup memory holds
/// 256 complex values).
const FFT_MAX: usize = 256;

/// Whether a side of `n` takes the fast transform: a power of two in [2, [`FFT_MAX`]].
fn fft_side(n: usize) -> bool {
    n.is_power_of_two() && (2..=FFT_MAX).contains(&n)
}

/// The fast transform's tables as (re, im) pairs: for the rows (N = w) e^{iπq/2N}, q < N, then e^{2πij/N},
/// j < N / 2; then the same for the columns (N = h). Laid out as `rows_fft` and `cols_fft` index them.
fn fft_tables(h: usize, w: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(3 * (h + w));
    for n in [w, h] {
        let nf = n as f64;
        let angles = (0..n)
            .map(|q| std::f64::consts::PI * q as f64 / (2.0 * nf))
            .chain((0..n / 2).map(|j| 2.0 * std::f64::consts::PI * j as f64 / nf));
        for a in angles {
            out.extend([a.cos() as f32, a.sin() as f32]);
        }
    }
    out
}

/// One frame's spectra `ŝ, t̂` on the GPU with its scratch buffers, the `f32` result buffer and the `Rgba8Unorm`
/// texture that each [`GpuBlendFrame::reblend`] rewrites (register [`GpuBlendFrame::texture_view`] with a renderer).
#[derive(Debug)]
pub struct GpuBlendFrame {
    c: usize,
    h: usize,
    w: usize,
    /// Both sides take the fast transform (`basis` holds its tables, not the DCT-III bases).
    fast: bool,
    params: wgpu::Buffer,
    result: wgpu::Buffer,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    bind: wgpu::BindGroup,
}

impl GpuBlendFrame {
    /// Transforms `source` (warped real frame) and `target` (generated frame), planar `c × h × w` with `(h, w)` the
    /// plan's size, on the CPU and uploads the spectra, `μ` and the fast transform's tables (sides that are powers of
    /// two) or the DCT-III bases.
    ///
    /// # Errors
    /// [`GpuError::Input`] when a length does not match.
    pub fn new(
        device: &wgpu::Device,
        pipeline: &BlendPipeline,
        plan: &BlendPlan,
        source: &[f32],
        target: &[f32],
        c: usize,
    ) -> Result<Self, GpuError> {
        let (h, w) = plan.size();
        check_sizes(source, target, c, (h, w))?;
        let s_hat = plan.forward(source, c);
        let t_hat = plan.forward(target, c);
        let mu: Vec<f32> = plan.eigenvalues().iter().map(|&m| m as f32).collect();
        let fast = fft_side(h) && fft_side(w);
        let basis = if fast {
            fft_tables(h, w)
        } else {
            // B_h as is, then B_w transposed (see shaders/blend.wgsl).
            let mut basis = dct3_basis(h);
            let bw = dct3_basis(w);
            basis.extend((0..w * w).map(|p| bw[(p % w) * w + p / w]));
            basis
        };
        let init = |label: &str, data: &[f32]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(data),
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let s_buf = init("chad blend source spectrum", &s_hat);
        let t_buf = init("chad blend target spectrum", &t_hat);
        let mu_buf = init("chad blend eigenvalues", &mu);
        let basis_buf = init("chad blend DCT-III bases", &basis);
        let n_bytes = (c * h * w * 4) as u64;
        let scratch = |label: &str, extra: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: n_bytes,
                usage: wgpu::BufferUsages::STORAGE | extra,
                mapped_at_creation: false,
            })
        };
        let f_hat = scratch("chad blend blended spectrum", wgpu::BufferUsages::empty());
        let tmp = scratch("chad blend row-transformed spectrum", wgpu::BufferUsages::empty());
        let result = scratch("chad blend result", wgpu::BufferUsages::COPY_SRC);
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("chad blend params"),
            size: std::mem::size_of::<BlendParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("chad blend texture"),
            size: wgpu::Extent3d { width: w as u32, height: h as u32, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: BLEND_TEXTURE_FORMAT,
            usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some("chad blend texture view"), ..Default::default() });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("chad blend bind group"),
            layout: &pipeline.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: s_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: t_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: mu_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: basis_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: f_hat.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: tmp.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: result.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 8, resource: wgpu::BindingResource::TextureView(&view) },
            ],
        });
        Ok(Self { c, h, w, fast, params, result, texture, view, bind })
    }

    /// Image size `(h, w)` and channel count `c`.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.c, self.h, self.w)
    }

    /// The `Rgba8Unorm` texture (`STORAGE_BINDING | TEXTURE_BINDING | COPY_SRC`) holding the last re-blend, clamped
    /// to `[0, 1]`: channels 0..3 as RGB (1 channel as grey), alpha 1 unless `c = 4`.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// A view of [`GpuBlendFrame::texture`] (e.g. for `egui_wgpu::Renderer::register_native_texture`).
    pub fn texture_view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Submits the re-blend at `lambda` (`+∞` gives the target; `0` the source shifted to the target's mean, as
    /// [`crate::synth::blend::BlendSpectra::blend`]). Does not wait; read with [`GpuBlendFrame::read_result`].
    ///
    /// # Errors
    /// [`GpuError::Input`] when `lambda` is negative or NaN.
    pub fn reblend(&self, device: &wgpu::Device, queue: &wgpu::Queue, pipeline: &BlendPipeline, lambda: f32) -> Result<(), GpuError> {
        if lambda.is_nan() || lambda < 0.0 {
            return Err(GpuError::Input(format!("λ must be ≥ 0, got {lambda}")));
        }
        let (c, h, w) = (self.c, self.h, self.w);
        let inf = lambda.is_infinite();
        let params = BlendParams {
            c: c as u32,
            h: h as u32,
            w: w as u32,
            lambda_inf: u32::from(inf),
            lambda: if inf { 0.0 } else { lambda },
            log_h: h.trailing_zeros(),
            log_w: w.trailing_zeros(),
            _pad: 0,
        };
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("chad blend encoder") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("chad blend pass"), timestamp_writes: None });
            pass.set_bind_group(0, &self.bind, &[]);
            if self.fast {
                // Two lines per invocation, 8 invocations per workgroup (shaders/blend.wgsl).
                pass.set_pipeline(&pipeline.rows_fft);
                pass.dispatch_workgroups(groups(c * h / 2, 8), 1, 1);
                pass.set_pipeline(&pipeline.cols_fft);
                pass.dispatch_workgroups(groups(c * w / 2, 8), 1, 1);
                pass.set_pipeline(&pipeline.pack);
                pass.dispatch_workgroups(groups(w, 16), groups(h, 16), 1);
            } else {
                pass.set_pipeline(&pipeline.blend);
                pass.dispatch_workgroups(groups(c * h * w, 256), 1, 1);
                pass.set_pipeline(&pipeline.rows);
                pass.dispatch_workgroups(groups(w, 16), groups(h, 16), c as u32);
                pass.set_pipeline(&pipeline.cols);
                pass.dispatch_workgroups(groups(w, 16), groups(h, 16), 1);
            }
        }
        queue.submit([enc.finish()]);
        Ok(())
    }

    /// Reads the last re-blend back as planar `f32` `c × h × w` (not clamped).
    ///
    /// # Errors
    /// A failed read-back.
    pub fn read_result(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Vec<f32>, GpuError> {
        let bytes = read_buffer(device, queue, &self.result, (self.c * self.h * self.w * 4) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Reads the texture back as tightly packed RGBA8 rows (`h × w × 4` bytes).
    ///
    /// # Errors
    /// A failed read-back.
    pub fn read_texture(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Vec<u8>, GpuError> {
        let (h, w) = (self.h as u32, self.w as u32);
        let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("chad blend texture readback"),
            size: u64::from(row * h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("chad blend texture readback encoder") });
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &staging,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(h) },
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
        queue.submit([enc.finish()]);
        let bytes = map_and_read(device, &staging)?;
        Ok(bytes.chunks_exact(row as usize).flat_map(|r| r[..(w * 4) as usize].iter().copied()).collect())
    }
}
