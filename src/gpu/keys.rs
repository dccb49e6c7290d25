//! A segment's two keys resident on the GPU for the default in-between
//! (`crate::inbetween::warp`'s `Keys::part` with B-spline sampling): their pixels, their B-spline
//! coefficients (prefiltered once), their fine-band energies (keep texture's targets) and motion
//! supports (the fallback's); per in-between one submission samples both keys, warps what they
//! carry, blends (keep texture or plain) and mixes with the dissolve, and one read-back returns
//! the two warped keys and the blend.

use super::bspline::GpuBspline;
use super::compute::{buffer, encoder, submit_and_read, upload};
use super::texture::Shape;
use super::{GpuContext, GpuError};
use crate::image_buf::PlanarRef;

/// The keys of one segment on the GPU.
#[derive(Debug)]
pub struct GpuKeys {
    shape: Shape,
    /// A's planes then B's.
    keys: wgpu::Buffer,
    splines: (GpuBspline, GpuBspline),
    /// Each key's [`fine_energy`](crate::synth::texture::fine_energy) (with keep texture).
    energies: Option<(wgpu::Buffer, wgpu::Buffer)>,
    /// Each key's motion support (with the fallback).
    supports: Option<(wgpu::Buffer, wgpu::Buffer)>,
}

/// One in-between drawn on the GPU: both keys resampled onto it and their blend (`c × h × w` each).
#[derive(Debug)]
pub struct GpuPart {
    pub a: Vec<f32>,
    pub b: Vec<f32>,
    pub blend: Vec<f32>,
}

/// The displacement fields of one in-between's two keys (`2 × h × w` each), on the host or
/// already on the GPU.
#[derive(Debug, Clone, Copy)]
pub enum Fields<'a> {
    /// `u_A`, `u_B`.
    Host(&'a [f32], &'a [f32]),
    /// One buffer of `u_A` then `u_B` (what [`SplatPipeline::flows_to_buffer`](super::SplatPipeline::flows_to_buffer) leaves).
    Resident(&'a wgpu::Buffer),
}

impl GpuKeys {
    /// Uploads the keys (planar, same shape), prefilters them and, with `keep_texture`, measures
    /// their fine-band energies (submitted, not waited for).
    ///
    /// # Errors
    /// [`GpuError::Input`] for keys that differ in shape or are smaller than 2×2, or whose pair is
    /// larger than one storage binding of the device may be (`max_storage_buffer_binding_size`:
    /// 128 MiB by default, about 2.8 megapixels of RGB).
    pub fn new(ctx: &GpuContext, (a, b): (PlanarRef<'_>, PlanarRef<'_>), keep_texture: bool) -> Result<Self, GpuError> {
        let shape = (a.c(), a.h(), a.w());
        if !a.same_size(b) || a.c() != b.c() || a.c() == 0 || a.h() < 2 || a.w() < 2 {
            return Err(GpuError::Input(format!("keys: {}×{}×{} and {}×{}×{}", a.c(), a.h(), a.w(), b.c(), b.h(), b.w())));
        }
        let (c, h, w) = shape;
        let device = &ctx.device;
        let limits = device.limits();
        let pair = (2 * c * h * w * 4) as u64;
        if pair > limits.max_storage_buffer_binding_size.min(limits.max_buffer_size) {
            return Err(GpuError::Input(format!("keys: a pair of {c}×{h}×{w} is larger than the device's storage bindings")));
        }
        let keys = upload(device, "chad keys", &[a.data(), b.data()].concat());
        let mut enc = encoder(device, "chad keys");
        let splines = (
            ctx.bspline.prefilter_buffer(device, &mut enc, (&keys, 0), shape),
            ctx.bspline.prefilter_buffer(device, &mut enc, (&keys, c), shape),
        );
        let energies = keep_texture.then(|| {
            let (_, blurred) = ctx.texture.stats(device, &mut enc, &keys, shape);
            let (ea, eb) = (buffer(device, "chad key energy a", h * w), buffer(device, "chad key energy b", h * w));
            let plane = (h * w * 4) as u64;
            enc.copy_buffer_to_buffer(&blurred, 0, &ea, 0, plane);
            enc.copy_buffer_to_buffer(&blurred, plane, &eb, 0, plane);
            (ea, eb)
        });
        ctx.queue.submit([enc.finish()]);
        Ok(Self { shape, keys, splines, energies, supports: None })
    }

    /// The keys with their motion supports (`h × w` each), so that [`GpuKeys::part`] falls back.
    pub fn with_supports(mut self, device: &wgpu::Device, (ga, gb): (&[f32], &[f32])) -> Self {
        self.supports = Some((upload(device, "chad key support a", ga), upload(device, "chad key support b", gb)));
        self
    }

    /// The in-between at `t` whose pixels take key A from p + `ua`(p) and key B from p + `ub`(p)
    /// (`2 × h × w` each): both keys B-spline sampled (clamped to [0, 1]), their energies and
    /// supports warped bilinearly by the same fields, keep texture's blend (or the plain one
    /// without `keep_texture`, or at t = 0 or 1), then the fallback's mix where the keys carry
    /// supports.
    ///
    /// # Errors
    /// [`GpuError::Input`] for fields of the wrong length; a failed read-back.
    pub fn part(&self, ctx: &GpuContext, fields: Fields<'_>, t: f32) -> Result<GpuPart, GpuError> {
        let (c, h, w) = self.shape;
        let (n, device) = (c * h * w, &ctx.device);
        let mut enc = encoder(device, "chad part");
        let (ua, ub) = match fields {
            Fields::Host(ua, ub) if ua.len() == 2 * h * w && ub.len() == 2 * h * w => {
                (upload(device, "chad part field a", ua), upload(device, "chad part field b", ub))
            }
            Fields::Host(ua, ub) => {
                return Err(GpuError::Input(format!("part: fields of {} and {} values for {h}×{w}", ua.len(), ub.len())))
            }
            Fields::Resident(both) if both.size() >= (16 * h * w) as u64 => {
                let (ua, ub) = (buffer(device, "chad part field a", 2 * h * w), buffer(device, "chad part field b", 2 * h * w));
                let half = (8 * h * w) as u64;
                enc.copy_buffer_to_buffer(both, 0, &ua, 0, half);
                enc.copy_buffer_to_buffer(both, half, &ub, 0, half);
                (ua, ub)
            }
            Fields::Resident(both) => return Err(GpuError::Input(format!("part: a field buffer of {} bytes for {h}×{w}", both.size()))),
        };
        let pixels = buffer(device, "chad part warped keys", 2 * n);
        ctx.bspline.sample_into(device, &mut enc, &self.splines.0, &ua, (&pixels, 0), true);
        ctx.bspline.sample_into(device, &mut enc, &self.splines.1, &ub, (&pixels, c), true);
        let moved = |enc: &mut wgpu::CommandEncoder, (pa, pb): &(wgpu::Buffer, wgpu::Buffer)| {
            let (qa, qb) = (buffer(device, "chad part carried a", h * w), buffer(device, "chad part carried b", h * w));
            ctx.warp.encode_buffers(device, enc, (1, h, w), (pa, &ua), &qa);
            ctx.warp.encode_buffers(device, enc, (1, h, w), (pb, &ub), &qb);
            (qa, qb)
        };
        let energies = self.energies.as_ref().map(|e| moved(&mut enc, e));
        let supports = self.supports.as_ref().map(|g| moved(&mut enc, g));
        let preserving = energies.is_some() && t > 0.0 && t < 1.0;
        let out = buffer(device, "chad part blend", n);
        let targets = energies.as_ref().map(|(a, b)| (a, b));
        ctx.texture.blend_into(device, &mut enc, (&pixels, self.shape), (t, preserving), targets, &out);
        if let Some((ga, gb)) = &supports {
            ctx.texture.fallback_into(device, &mut enc, (&self.keys, self.shape), ((ga, gb), 0), t, &out);
        }
        let mut read = submit_and_read(device, &ctx.queue, enc, &[(&pixels, 2 * n), (&out, n)])?;
        let blend = read.pop().unwrap_or_default();
        let mut a = read.pop().unwrap_or_default();
        let b = a.split_off(n);
        Ok(GpuPart { a, b, blend })
    }
}
