//! The bilinear warp `D(f, u)` as one compute kernel (`shaders/warp.wgsl`).

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::{groups, read_buffer, GpuError};
use crate::image_buf::PlanarRef;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct WarpParams {
    /// c, h, w, unused.
    image: [u32; 4],
    /// fh, fw, unused, unused.
    field: [u32; 4],
}

/// The warp compute pipeline, built once per device.
#[derive(Debug)]
pub struct WarpPipeline {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
}

pub(crate) fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

pub(crate) fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

/// One warp's inputs: a planar `c × h × w` image and a `2 × fh × fw` field (x offsets, then y
/// offsets, in output pixels); a field smaller than the image is upsampled bilinearly first.
#[derive(Debug, Clone, Copy)]
pub struct WarpInput<'a> {
    pub image: PlanarRef<'a>,
    pub field: &'a [f32],
    pub field_hw: (usize, usize),
}

impl WarpInput<'_> {
    /// Checks the sizes [`WarpPipeline::warp`] and the CPU fallback need.
    pub(crate) fn check(&self) -> Result<(), GpuError> {
        let WarpInput { image, field, field_hw } = *self;
        let (c, h, w) = (image.c(), image.h(), image.w());
        let (fh, fw) = field_hw;
        if c == 0 || h < 2 || w < 2 {
            return Err(GpuError::Input(format!("warp: need c ≥ 1 and an image of at least 2×2, got {c}×{h}×{w}")));
        }
        if fh == 0 || fw == 0 {
            return Err(GpuError::Input(format!("warp: empty field size {fh}×{fw}")));
        }
        if field.len() != 2 * fh * fw {
            return Err(GpuError::Input(format!("warp: field has {} values, expected 2×{fh}×{fw}", field.len())));
        }
        Ok(())
    }
}

impl WarpPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("chad warp shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/warp.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("chad warp bind group layout"),
            entries: &[uniform_entry(0), storage_entry(1, true), storage_entry(2, true), storage_entry(3, false)],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("chad warp pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("chad warp pipeline"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        Self { layout, pipeline }
    }

    /// Warps a planar `c × h × w` image by a `2 × fh × fw` field (x offsets then y offsets, in output pixels) and
    /// returns the planar result in a new GPU buffer (`STORAGE | COPY_SRC`, `c·h·w` f32 values). A field smaller
    /// than the image is upsampled bilinearly (half-pixel, edge-clamped) in the shader.
    ///
    /// # Errors
    /// [`GpuError::Input`] when `c = 0`, the image is smaller than 2×2, the field is empty or a length does not match.
    pub fn warp_to_buffer(&self, device: &wgpu::Device, queue: &wgpu::Queue, input: &WarpInput) -> Result<wgpu::Buffer, GpuError> {
        input.check()?;
        let WarpInput { image, field, field_hw } = *input;
        let (c, hw) = (image.c(), (image.h(), image.w()));
        let (h, w) = hw;
        let params = WarpParams { image: [c as u32, h as u32, w as u32, 0], field: [field_hw.0 as u32, field_hw.1 as u32, 0, 0] };
        let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("chad warp params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let image_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("chad warp image"),
            contents: bytemuck::cast_slice(image.data()),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let field_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("chad warp field"),
            contents: bytemuck::cast_slice(field),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let out = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("chad warp output"),
            size: (image.len() * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("chad warp encoder") });
        self.encode(device, &mut enc, (&params_buf, (h, w)), (&image_buf, &field_buf), &out);
        queue.submit([enc.finish()]);
        Ok(out)
    }

    /// Records one warp: the image and field already in GPU buffers, `params` a [`WarpParams`]
    /// uniform, `out` (`c × h × w`) written.
    fn encode(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (params, (h, w)): (&wgpu::Buffer, (usize, usize)),
        (image, field): (&wgpu::Buffer, &wgpu::Buffer),
        out: &wgpu::Buffer,
    ) {
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("chad warp bind group"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: image.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: field.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: out.as_entire_binding() },
            ],
        });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("chad warp pass"), timestamp_writes: None });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(groups(w, 16), groups(h, 16), 1);
    }

    /// Records the warp of the `c × h × w` image in `image` by the full-size field in `field`
    /// (both GPU buffers) into `out`.
    pub(crate) fn encode_buffers(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (c, h, w): (usize, usize, usize),
        (image, field): (&wgpu::Buffer, &wgpu::Buffer),
        out: &wgpu::Buffer,
    ) {
        let params = WarpParams { image: [c as u32, h as u32, w as u32, 0], field: [h as u32, w as u32, 0, 0] };
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("chad warp params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        self.encode(device, enc, (&params, (h, w)), (image, field), out);
    }

    /// [`WarpPipeline::warp_to_buffer`], read back as planar `f32` (`c × h × w`).
    ///
    /// # Errors
    /// As [`WarpPipeline::warp_to_buffer`], or a failed read-back.
    pub fn warp(&self, device: &wgpu::Device, queue: &wgpu::Queue, input: &WarpInput) -> Result<Vec<f32>, GpuError> {
        let out = self.warp_to_buffer(device, queue, input)?;
        let bytes = read_buffer(device, queue, &out, (input.image.len() * 4) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}
