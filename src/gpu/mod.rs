//! GPU (wgpu compute) versions of the per-frame image operations, with a CPU fallback.
//!
//! - [`warp`]: the bilinear backward warp `D(f, u)` of [`crate::image_buf::warp_cpu`], with the field at full
//!   resolution or at a lower one, upsampled bilinearly in the shader like [`crate::image_buf::resample::upsample_cpu`].
//! - [`blend`]: the λ re-blend of [`crate::synth::blend::BlendSpectra::blend`]: the spectra `ŝ, t̂` stay in GPU
//!   buffers per frame; a λ change is one per-frequency blend kernel and one separable inverse DCT (two matrix
//!   products with precomputed DCT-III bases), written to an `Rgba8Unorm` storage texture and an `f32` buffer.
//!
//! - [`bspline`], [`splat`], [`texture`], [`keys`]: the default in-between's per-frame stages (B-spline
//!   sampling of prefiltered keys, forward splatting of the flows, keep texture's blend and the fallback's
//!   mix), each the twin of its CPU function; [`GpuKeys`] keeps a segment's keys resident and draws one
//!   in-between per submission.
//!
//! A [`GpuContext`] is built from an application's `(Device, Queue)` ([`GpuContext::from_device`]) or headless
//! ([`GpuContext::headless`]); its pipelines are built once. [`Backend`] picks the GPU when an adapter exists and
//! the CPU references otherwise.

pub mod blend;
pub mod bspline;
mod compute;
pub mod keys;
pub mod splat;
pub mod texture;
pub mod warp;

use std::sync::mpsc;

pub use blend::{BlendPipeline, GpuBlendFrame};
pub use bspline::{BsplinePipeline, GpuBspline};
pub use keys::{Fields, GpuKeys, GpuPart};
pub use splat::{GpuSplatKeys, SplatPipeline};
pub use texture::TexturePipeline;
pub use warp::{WarpInput, WarpPipeline};

use crate::image_buf::{Planar, PlanarRef};
use crate::synth::blend::{BlendPlan, BlendSpectra};

/// What every GPU failure says the artist can do: draw on the CPU instead.
pub const CPU_HINT: &str = "turn off “Warp and blend on the GPU” in the inspector (on the command line, `--gpu off`) to use the CPU";

/// The first GPU step of this run that failed and was done on the CPU instead.
static FELL_BACK: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// A GPU step that failed and is done on the CPU instead: said once a run, on standard error
/// and by [`fallback`] (the editor's status bar), never silently. The frames are the same either
/// way (every shader has a CPU twin); only the speed differs.
pub fn fell_back(what: &str, err: &GpuError) {
    let said = format!("the GPU could not {what} ({err}), so it is done on the CPU; {CPU_HINT} and skip the attempt");
    if FELL_BACK.set(said).is_ok() {
        eprintln!("note: {}", fallback().unwrap_or_default());
    }
}

/// What [`fell_back`] said, once something fell back.
pub fn fallback() -> Option<&'static str> {
    FELL_BACK.get().map(String::as_str)
}

/// Errors of the GPU path.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No wgpu adapter (no GPU, and no software Vulkan driver such as Mesa's lavapipe).
    #[error("no GPU adapter found: {0}")]
    NoAdapter(String),
    #[error("could not open the GPU device: {0}")]
    RequestDevice(#[from] wgpu::RequestDeviceError),
    #[error("waiting for the GPU failed: {0}")]
    Poll(#[from] wgpu::PollError),
    #[error("reading a GPU buffer back failed: {0}")]
    Map(String),
    #[error("invalid input: {0}")]
    Input(String),
}

/// A wgpu device and queue with the compute pipelines of this module, built once.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub warp: WarpPipeline,
    pub blend: BlendPipeline,
    pub bspline: BsplinePipeline,
    pub splat: SplatPipeline,
    pub texture: TexturePipeline,
    info: String,
    /// Whether the adapter is a software one (lavapipe), known for [`GpuContext::headless`] only.
    software: bool,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext").field("info", &self.info).finish_non_exhaustive()
    }
}

impl GpuContext {
    /// Wraps an existing device and queue (e.g. the egui renderer's) and builds the pipelines on it.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: impl Into<String>) -> Self {
        let warp = WarpPipeline::new(&device);
        let blend = BlendPipeline::new(&device);
        let (bspline, splat, texture) = (BsplinePipeline::new(&device), SplatPipeline::new(&device), TexturePipeline::new(&device));
        Self { device, queue, warp, blend, bspline, splat, texture, info: info.into(), software: false }
    }

    /// Requests any adapter (any backend, `force_fallback_adapter: false`) and a device with default limits.
    /// Logs the adapter on stderr once.
    ///
    /// # Errors
    /// [`GpuError::NoAdapter`] when there is none; [`GpuError::RequestDevice`] when the device cannot be opened.
    pub fn headless() -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let ai = adapter.get_info();
        let info = format!("{} ({:?}, {:?}, driver {} {})", ai.name, ai.backend, ai.device_type, ai.driver, ai.driver_info);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("chad gpu device"),
            // The adapter's own storage-buffer sizes, so that the default in-between's key pairs fit
            // at output sizes past the defaults' 128 MiB (4K).
            required_limits: wgpu::Limits {
                max_storage_buffer_binding_size: adapter.limits().max_storage_buffer_binding_size,
                max_buffer_size: adapter.limits().max_buffer_size,
                ..wgpu::Limits::default().using_resolution(adapter.limits())
            },
            ..Default::default()
        }))?;
        eprintln!("chad gpu: using adapter {info}");
        let software = ai.device_type == wgpu::DeviceType::Cpu;
        Ok(Self { software, ..Self::from_device(device, queue, info) })
    }

    /// Which adapter this context runs on (name, backend, type, driver), or what [`GpuContext::from_device`] was given.
    pub fn info(&self) -> &str {
        &self.info
    }

    /// Whether [`GpuContext::headless`] found only a software adapter (Mesa's lavapipe), slower than the
    /// CPU references.
    pub fn is_software(&self) -> bool {
        self.software
    }

    /// [`WarpPipeline::warp`] on this context.
    ///
    /// # Errors
    /// See [`WarpPipeline::warp`].
    pub fn warp(&self, image: PlanarRef<'_>, field: &[f32], field_hw: (usize, usize)) -> Result<Planar, GpuError> {
        let out = self.warp.warp(&self.device, &self.queue, &WarpInput { image, field, field_hw })?;
        Ok(Planar::new(out, image.c(), image.h(), image.w()))
    }
}

/// Where the per-frame operations run: a GPU context, or the CPU references.
#[derive(Debug)]
pub enum Backend {
    Gpu(Box<GpuContext>),
    Cpu,
}

/// One frame prepared for λ re-blends on a [`Backend`].
pub enum BlendFrame {
    Gpu(GpuBlendFrame),
    Cpu { plan: BlendPlan, spectra: BlendSpectra },
}

impl std::fmt::Debug for BlendFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Gpu(g) => f.debug_tuple("Gpu").field(g).finish(),
            Self::Cpu { plan, .. } => f.debug_struct("Cpu").field("plan", plan).finish_non_exhaustive(),
        }
    }
}

impl Backend {
    /// The GPU when [`GpuContext::headless`] finds a real (hardware) adapter, else the CPU (with a note on
    /// stderr): a software adapter such as lavapipe is slower than the CPU references.
    pub fn auto() -> Self {
        match GpuContext::headless() {
            Ok(ctx) if ctx.is_software() => {
                eprintln!("chad gpu: {} is a software adapter, slower than the CPU; using the CPU", ctx.info());
                Self::Cpu
            }
            Ok(ctx) => Self::Gpu(Box::new(ctx)),
            Err(e) => {
                eprintln!("chad gpu: {e}; using the CPU");
                Self::Cpu
            }
        }
    }

    /// The GPU context, on the GPU.
    pub fn context(&self) -> Option<&GpuContext> {
        match self {
            Self::Gpu(ctx) => Some(ctx),
            Self::Cpu => None,
        }
    }

    /// `D(image, field)` for a planar `c × h × w` image and a `2 × fh × fw` field (upsampled bilinearly to
    /// `h × w` first when smaller).
    ///
    /// # Errors
    /// GPU failures, or sizes that do not match (see [`WarpPipeline::warp`]).
    pub fn warp(&self, image: PlanarRef<'_>, field: &[f32], field_hw: (usize, usize)) -> Result<Planar, GpuError> {
        match self {
            Self::Gpu(ctx) => ctx.warp(image, field, field_hw),
            Self::Cpu => {
                WarpInput { image, field, field_hw }.check()?;
                let hw = (image.h(), image.w());
                if field_hw == hw {
                    Ok(crate::image_buf::warp_cpu(image, field))
                } else {
                    let full = crate::image_buf::resample::upsample_cpu(field, 2, field_hw, hw);
                    Ok(crate::image_buf::warp_cpu(image, &full))
                }
            }
        }
    }

    /// Transforms `source` and `target` (planar `c × h × w`) once for later [`Backend::reblend`] calls.
    ///
    /// # Errors
    /// GPU failures or mismatched sizes.
    pub fn prepare_blend(&self, source: &[f32], target: &[f32], c: usize, hw: (usize, usize)) -> Result<BlendFrame, GpuError> {
        blend::check_sizes(source, target, c, hw)?;
        let plan = BlendPlan::new(hw.0, hw.1);
        match self {
            Self::Gpu(ctx) => Ok(BlendFrame::Gpu(GpuBlendFrame::new(&ctx.device, &ctx.blend, &plan, source, target, c)?)),
            Self::Cpu => {
                let spectra = BlendSpectra::new(&plan, source, target, c);
                Ok(BlendFrame::Cpu { plan, spectra })
            }
        }
    }

    /// The screened-Poisson blend of a prepared frame at `lambda`, read back as planar `f32` (on the GPU the
    /// frame's RGBA8 texture is updated too).
    ///
    /// # Errors
    /// GPU failures, a negative or NaN `lambda`, or a frame prepared on another backend.
    pub fn reblend(&self, frame: &BlendFrame, lambda: f32) -> Result<Vec<f32>, GpuError> {
        match (self, frame) {
            (Self::Gpu(ctx), BlendFrame::Gpu(g)) => {
                g.reblend(&ctx.device, &ctx.queue, &ctx.blend, lambda)?;
                g.read_result(&ctx.device, &ctx.queue)
            }
            (_, BlendFrame::Cpu { plan, spectra }) => {
                if lambda.is_nan() || lambda < 0.0 {
                    return Err(GpuError::Input(format!("λ must be ≥ 0, got {lambda}")));
                }
                Ok(spectra.blend(plan, lambda))
            }
            (Self::Cpu, BlendFrame::Gpu(_)) => Err(GpuError::Input("a GPU blend frame cannot be re-blended on the CPU backend".into())),
        }
    }
}

/// Copies `size` bytes of `src` (which needs `COPY_SRC`) into a mapped staging buffer and returns them.
pub(crate) fn read_buffer(device: &wgpu::Device, queue: &wgpu::Queue, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("chad readback staging"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("chad readback encoder") });
    enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
    queue.submit([enc.finish()]);
    map_and_read(device, &staging)
}

/// Maps a `MAP_READ` buffer, waits, and copies its contents out.
pub(crate) fn map_and_read(device: &wgpu::Device, staging: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
    let (tx, rx) = mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv().map_err(|e| GpuError::Map(e.to_string()))?.map_err(|e| GpuError::Map(e.to_string()))?;
    let bytes = staging.get_mapped_range(..).map_err(|e| GpuError::Map(e.to_string()))?.to_vec();
    staging.unmap();
    Ok(bytes)
}

/// Workgroup count covering `n` items with groups of `size`.
pub(crate) fn groups(n: usize, size: u32) -> u32 {
    (n as u32).div_ceil(size)
}
