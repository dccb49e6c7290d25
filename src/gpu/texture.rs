//! Keep texture and the fallback's mix on the GPU (`shaders/texture.wgsl`), the twins of
//! [`crate::synth::texture::fine_energy`], [`crate::synth::texture::preserving_blend_to`] (at one
//! weight t for every pixel) and the mix of [`crate::inbetween::warp::WarpPart::blend`]. The
//! images are pairs: a's `c` planes then b's, in one buffer.

use bytemuck::{Pod, Zeroable};

use super::compute::{buffer, encoder, submit_and_read, upload, Kernels};
use super::{groups, GpuError};
use crate::image_buf::PlanarRef;
use crate::synth::texture::{BAND_RADIUS, STATS_RADIUS};

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Params {
    /// Planes (or channels), h, w, box radius.
    dims: [u32; 4],
    /// Flags (bit 0: the band; bit 1: targets given), the support's carried plane, unused ×2.
    opts: [u32; 4],
    /// t, unused ×3.
    t: [f32; 4],
}

/// Bit 0 of [`Params::opts`]: the fine band instead of the mean.
const BAND: u32 = 1;
/// Bit 1: keep texture's targets given.
const TARGETS: u32 = 2;

/// The texture pipelines, built once per device.
#[derive(Debug)]
pub struct TexturePipeline {
    kernels: Kernels,
    rows: wgpu::ComputePipeline,
    cols: wgpu::ComputePipeline,
    stats: wgpu::ComputePipeline,
    gain: wgpu::ComputePipeline,
    plain: wgpu::ComputePipeline,
    fallback: wgpu::ComputePipeline,
    dummy: wgpu::Buffer,
}

/// An image pair's size: channels per image, h, w.
pub(crate) type Shape = (usize, usize, usize);

impl TexturePipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let kernels = Kernels::new(device, "chad texture", include_str!("../../shaders/texture.wgsl"), 5, 1);
        let p = |e| kernels.pipeline(device, e);
        let (rows, cols, stats, gain, plain, fallback) =
            (p("box_rows"), p("box_cols"), p("stats"), p("gain_blend"), p("plain"), p("fallback"));
        let dummy = buffer(device, "chad texture unused", 1);
        Self { kernels, rows, cols, stats, gain, plain, fallback, dummy }
    }

    fn run(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        params: &Params,
        ins: &[&wgpu::Buffer],
        out: &wgpu::Buffer,
    ) {
        let mut bufs = [&self.dummy; 6];
        bufs[..ins.len()].copy_from_slice(ins);
        bufs[5] = out;
        let (h, w) = (params.dims[1] as usize, params.dims[2] as usize);
        let z = if std::ptr::eq(pipeline, &self.rows) || std::ptr::eq(pipeline, &self.cols) { params.dims[0] } else { 1 };
        self.kernels.dispatch(device, enc, (pipeline, params), &bufs, (groups(w, 16), groups(h, 16), z));
    }

    /// Records the clipped box mean of radius `r` of `planes` planes of `src` into `dst`, or with
    /// `band` `src` minus it.
    fn box_mean(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (src, dst): (&wgpu::Buffer, &wgpu::Buffer),
        (planes, h, w): Shape,
        r: usize,
        band: bool,
    ) {
        let tmp = buffer(device, "chad texture rows", planes * h * w);
        let dims = [planes as u32, h as u32, w as u32, r as u32];
        self.run(device, enc, &self.rows, &Params { dims, opts: [0; 4], t: [0.0; 4] }, &[src], &tmp);
        let opts = [if band { BAND } else { 0 }, 0, 0, 0];
        self.run(device, enc, &self.cols, &Params { dims, opts, t: [0.0; 4] }, &[&tmp, src], dst);
    }

    /// Records the fine bands of a pair (`2c` planes) and their blurred energies and correlation
    /// (3 planes: v_a, v_b, c_ab; v_a is [`fine_energy`](crate::synth::texture::fine_energy) of a).
    pub(crate) fn stats(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        pair: &wgpu::Buffer,
        (c, h, w): Shape,
    ) -> (wgpu::Buffer, wgpu::Buffer) {
        let bands = buffer(device, "chad texture bands", 2 * c * h * w);
        self.box_mean(device, enc, (pair, &bands), (2 * c, h, w), BAND_RADIUS, true);
        let sums = buffer(device, "chad texture energies", 3 * h * w);
        self.run(
            device,
            enc,
            &self.stats,
            &Params { dims: [c as u32, h as u32, w as u32, 0], opts: [0; 4], t: [0.0; 4] },
            &[&bands],
            &sums,
        );
        let blurred = buffer(device, "chad texture local energies", 3 * h * w);
        self.box_mean(device, enc, (&sums, &blurred), (3, h, w), STATS_RADIUS, false);
        (bands, blurred)
    }

    /// Records the blend of the pair at `t` into `out` (`c` planes): keep texture's
    /// (`preserving`), towards the energies in plane 0 of `targets` where given, or the plain one.
    pub(crate) fn blend_into(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (pair, shape): (&wgpu::Buffer, Shape),
        (t, preserving): (f32, bool),
        targets: Option<(&wgpu::Buffer, &wgpu::Buffer)>,
        out: &wgpu::Buffer,
    ) {
        let (c, h, w) = shape;
        let dims = [c as u32, h as u32, w as u32, 0];
        if !preserving {
            return self.run(device, enc, &self.plain, &Params { dims, opts: [0; 4], t: [t, 0.0, 0.0, 0.0] }, &[&self.dummy, pair], out);
        }
        let (bands, blurred) = self.stats(device, enc, pair, shape);
        let (ea, eb) = targets.unwrap_or((&self.dummy, &self.dummy));
        let opts = [if targets.is_some() { TARGETS } else { 0 }, 0, 0, 0];
        self.run(device, enc, &self.gain, &Params { dims, opts, t: [t, 0.0, 0.0, 0.0] }, &[&bands, pair, &blurred, ea, eb], out);
    }

    /// Records the fallback's mix into `out` (`c` planes, in place): keep = (1 − t)·g_A + t·g_B
    /// from plane `plane` of `supports`, with the dissolve (1 − t)·A + t·B of the pair `keys`.
    pub(crate) fn fallback_into(
        &self,
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        (keys, shape): (&wgpu::Buffer, Shape),
        (supports, plane): ((&wgpu::Buffer, &wgpu::Buffer), usize),
        t: f32,
        out: &wgpu::Buffer,
    ) {
        let (c, h, w) = shape;
        let params = Params { dims: [c as u32, h as u32, w as u32, 0], opts: [0, plane as u32, 0, 0], t: [t, 0.0, 0.0, 0.0] };
        self.run(device, enc, &self.fallback, &params, &[keys, &self.dummy, supports.0, supports.1], out);
    }

    /// [`fine_energy`](crate::synth::texture::fine_energy) of `img` on the GPU, read back.
    ///
    /// # Errors
    /// A failed read-back.
    pub fn fine_energy(&self, device: &wgpu::Device, queue: &wgpu::Queue, img: PlanarRef<'_>) -> Result<Vec<f32>, GpuError> {
        let (c, h, w) = (img.c(), img.h(), img.w());
        let pair = upload(device, "chad texture image", &[img.data(), img.data()].concat());
        let mut enc = encoder(device, "chad fine energy");
        let (_, blurred) = self.stats(device, &mut enc, &pair, (c, h, w));
        Ok(submit_and_read(device, queue, enc, &[(&blurred, h * w)])?.remove(0))
    }

    /// [`preserving_blend_to`](crate::synth::texture::preserving_blend_to) of `a` and `b` at weight `t`
    /// everywhere on the GPU, read back.
    ///
    /// # Errors
    /// [`GpuError::Input`] for shapes that differ; a failed read-back.
    pub fn preserving_blend(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        (a, b): (PlanarRef<'_>, PlanarRef<'_>),
        t: f32,
        targets: Option<(&[f32], &[f32])>,
    ) -> Result<Vec<f32>, GpuError> {
        if !a.same_size(b) || a.c() != b.c() {
            return Err(GpuError::Input("preserving blend: a and b differ in shape".into()));
        }
        let shape = (a.c(), a.h(), a.w());
        let pair = upload(device, "chad texture pair", &[a.data(), b.data()].concat());
        let targets = targets.map(|(ea, eb)| (upload(device, "chad texture target a", ea), upload(device, "chad texture target b", eb)));
        let out = buffer(device, "chad texture blend", a.len());
        let mut enc = encoder(device, "chad preserving blend");
        self.blend_into(device, &mut enc, (&pair, shape), (t, true), targets.as_ref().map(|(a, b)| (a, b)), &out);
        Ok(submit_and_read(device, queue, enc, &[(&out, a.len())])?.remove(0))
    }

    /// The fallback's mix of `warped` (`c × h × w`) on the GPU, read back: keep from the supports
    /// `g_a`, `g_b` (`h × w`), the dissolve of the keys `a`, `b`.
    ///
    /// # Errors
    /// A failed read-back.
    pub fn fallback(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        warped: PlanarRef<'_>,
        (a, b): (&[f32], &[f32]),
        (ga, gb): (&[f32], &[f32]),
        t: f32,
    ) -> Result<Vec<f32>, GpuError> {
        let shape = (warped.c(), warped.h(), warped.w());
        let keys = upload(device, "chad fallback keys", &[a, b].concat());
        let (ga, gb) = (upload(device, "chad fallback support a", ga), upload(device, "chad fallback support b", gb));
        let out = upload(device, "chad fallback blend", warped.data());
        let mut enc = encoder(device, "chad fallback");
        self.fallback_into(device, &mut enc, (&keys, shape), ((&ga, &gb), 0), t, &out);
        Ok(submit_and_read(device, queue, enc, &[(&out, warped.len())])?.remove(0))
    }
}
