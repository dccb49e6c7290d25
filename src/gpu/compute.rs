//! Small helpers the compute pipelines of the default in-between share: one bind group layout
//! per shader (a uniform, then storage buffers), pipelines per entry point, buffers, dispatches
//! and one read-back of several buffers at once.

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use super::warp::{storage_entry, uniform_entry};
use super::{map_and_read, GpuError};

/// A shader module with one bind group layout: binding 0 a uniform, bindings `1..=read` read-only
/// storage, then `write` read-write storage buffers.
#[derive(Debug)]
pub(crate) struct Kernels {
    module: wgpu::ShaderModule,
    pub(crate) layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    name: &'static str,
}

impl Kernels {
    pub(crate) fn new(device: &wgpu::Device, name: &'static str, source: &'static str, read: u32, write: u32) -> Self {
        let module = device
            .create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(name), source: wgpu::ShaderSource::Wgsl(source.into()) });
        let mut entries = vec![uniform_entry(0)];
        entries.extend((1..=read).map(|b| storage_entry(b, true)));
        entries.extend((read + 1..=read + write).map(|b| storage_entry(b, false)));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(name), entries: &entries });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(name),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Self { module, layout, pipeline_layout, name }
    }

    /// The pipeline of one entry point.
    pub(crate) fn pipeline(&self, device: &wgpu::Device, entry: &'static str) -> wgpu::ComputePipeline {
        device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&self.pipeline_layout),
            module: &self.module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    /// Records one dispatch of `pipeline` with `params` and `buffers` bound at 1, 2, … in order.
    pub(crate) fn dispatch<P: Pod>(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (pipeline, params): (&wgpu::ComputePipeline, &P),
        buffers: &[&wgpu::Buffer],
        groups: (u32, u32, u32),
    ) {
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(self.name),
            contents: bytemuck::bytes_of(params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() }];
        entries.extend(
            buffers.iter().enumerate().map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32 + 1, resource: b.as_entire_binding() }),
        );
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(self.name), layout: &self.layout, entries: &entries });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(self.name), timestamp_writes: None });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(groups.0, groups.1, groups.2);
    }
}

/// A new storage buffer of `len` f32 values (`STORAGE | COPY_SRC | COPY_DST`), zeroed.
pub(crate) fn buffer(device: &wgpu::Device, label: &str, len: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: (len.max(1) * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A storage buffer holding `data` (`STORAGE | COPY_SRC | COPY_DST`).
pub(crate) fn upload(device: &wgpu::Device, label: &str, data: &[f32]) -> wgpu::Buffer {
    if data.is_empty() {
        return buffer(device, label, 1);
    }
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(data),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
    })
}

/// A new encoder.
pub(crate) fn encoder(device: &wgpu::Device, label: &str) -> wgpu::CommandEncoder {
    device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
}

/// Submits `enc` after copying the first `len` f32 values of each buffer into one staging buffer,
/// waits, and returns them in order.
pub(crate) fn submit_and_read(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut enc: wgpu::CommandEncoder,
    reads: &[(&wgpu::Buffer, usize)],
) -> Result<Vec<Vec<f32>>, GpuError> {
    let total: usize = reads.iter().map(|(_, n)| n).sum();
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("chad read-back staging"),
        size: (total.max(1) * 4) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut at = 0;
    for (buf, n) in reads {
        enc.copy_buffer_to_buffer(buf, 0, &staging, at, (n * 4) as u64);
        at += (n * 4) as u64;
    }
    queue.submit([enc.finish()]);
    let values: Vec<f32> = bytemuck::pod_collect_to_vec(&map_and_read(device, &staging)?);
    let mut out = Vec::with_capacity(reads.len());
    let mut at = 0;
    for (_, n) in reads {
        out.push(values[at..at + n].to_vec());
        at += n;
    }
    Ok(out)
}
