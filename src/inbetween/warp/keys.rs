//! What every in-between of a segment needs of its two keys, whatever the motion: their pixels,
//! how they are resampled, and what each carries onto the in-between besides its pixels (its
//! fine-band energy for keep texture, its motion support for the flow motion's fallback). Built
//! once per segment ([`Keys::new`]); [`Keys::part`] turns one in-between's two displacement
//! fields into its [`WarpPart`].

use super::{gpu_err, Sampling, WarpOptions, WarpPart};
use crate::gpu::{Backend, Fields, GpuKeys};
use crate::image_buf::{warp_bicubic_cpu, warp_cpu, Bspline};
use crate::image_buf::{Planar, PlanarRef};
use crate::inbetween::Span;
use crate::model::ModelError;
use crate::pixels::planar_sized;
use crate::synth::texture::fine_energy;

/// A segment's keys, ready to be warped onto any of its in-betweens.
pub(super) struct Keys<'a> {
    pub(super) backend: &'a Backend,
    pub(super) res: usize,
    /// Key A's and key B's pixels, planar (`3 × res × res`).
    pub(super) a: Planar,
    pub(super) b: Planar,
    sampling: Sampling,
    /// The B-spline coefficients of each key, prefiltered once (with [`Sampling::Bspline`]).
    coeffs: Option<(Bspline, Bspline)>,
    keep_texture: bool,
    /// Whether `carried` starts with the keys' own fine-band energies (keep texture's targets).
    energy: bool,
    /// Whether `carried` ends with each key's motion support (the fallback's).
    support: bool,
    /// What each key carries onto the in-between besides its pixels, stacked so that one
    /// bilinear warp moves it all.
    carried: [Vec<f32>; 2],
    /// The keys resident on the GPU (on [`Backend::Gpu`] with [`Sampling::Bspline`]): their
    /// coefficients and energies live there instead of in `coeffs` and `carried`, and
    /// [`Keys::part`] draws the whole in-between there.
    gpu: Option<GpuKeys>,
}

impl<'a> Keys<'a> {
    /// The keys of `span` at `res`, with the sampling and blend of `opts`, warped on `backend`.
    pub(super) fn new(span: &Span, res: usize, backend: &'a Backend, opts: &WarpOptions) -> Self {
        Self::sized(span, (res, res), backend, opts)
    }

    /// [`Keys::new`] for keys of `(h, w)` pixels (`res` is then `h`, unused by what they do).
    pub(super) fn sized(span: &Span, (h, w): (usize, usize), backend: &'a Backend, opts: &WarpOptions) -> Self {
        let res = h;
        let (a, b) = (planar_sized(&span.a.pixels, (h, w)), planar_sized(&span.b.pixels, (h, w)));
        let bspline = opts.sampling == Sampling::Bspline;
        let gpu = match backend.context() {
            Some(ctx) if bspline => {
                GpuKeys::new(ctx, (a.view(), b.view()), opts.keep_texture).map_err(|e| crate::gpu::fell_back("hold the keys", &e)).ok()
            }
            _ => None,
        };
        let coeffs = (bspline && gpu.is_none()).then(|| (Bspline::new(a.view()), Bspline::new(b.view())));
        let carried = match opts.keep_texture && gpu.is_none() {
            true => [fine_energy(a.view()), fine_energy(b.view())],
            false => [Vec::new(), Vec::new()],
        };
        let (sampling, keep_texture) = (opts.sampling, opts.keep_texture);
        Self { backend, res, a, b, sampling, coeffs, keep_texture, energy: keep_texture, support: false, carried, gpu }
    }

    /// The keys carrying their motion support too (`res × res` each, A's and B's), so that
    /// [`Keys::part`] mixes the warped blend with the dissolve by it.
    pub(super) fn with_support(mut self, (a, b): (Vec<f32>, Vec<f32>)) -> Self {
        if let (Some(gpu), Some(ctx)) = (self.gpu.take(), self.backend.context()) {
            self.gpu = Some(gpu.with_supports(&ctx.device, (&a, &b)));
        }
        self.carried[0].extend(a);
        self.carried[1].extend(b);
        self.support = true;
        self
    }

    /// Each key's motion support (`res × res`), where it carries one.
    pub(super) fn support(&self) -> Option<(&[f32], &[f32])> {
        let hw = self.a.hw();
        let [a, b] = &self.carried;
        self.support.then(|| (&a[a.len() - hw..], &b[b.len() - hw..]))
    }

    /// The part at t = 0 or 1: the keys themselves, so that the blend is that key's pixels.
    pub(super) fn key_part(&self, t: f32) -> WarpPart {
        WarpPart { a: self.a.clone(), b: self.b.clone(), t, keep_texture: self.keep_texture, energy: None, fallback: None, blended: None }
    }

    /// Key B (`key_b`) or A resampled by the displacement field `u`, clamped to 0..1 where the
    /// sampling is a cubic (which overshoots).
    fn sample(&self, key_b: bool, u: &[f32]) -> Result<Planar, ModelError> {
        let img = if key_b { self.b.view() } else { self.a.view() };
        let clamp = |mut v: Planar| {
            v.data_mut().iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
            v
        };
        match (self.sampling, &self.coeffs) {
            (Sampling::Bspline, Some((ca, cb))) => Ok(clamp(if key_b { cb } else { ca }.warp(u))),
            (Sampling::Bicubic, _) => Ok(clamp(warp_bicubic_cpu(img, u))),
            _ => self.backend.warp(img, u, (img.h(), img.w())).map_err(gpu_err),
        }
    }

    /// The in-between at `t` whose pixels take key A from p + `ua`(p) and key B from
    /// p + `ub`(p): everything a key needs on the in-between, resampled by its motion (its
    /// pixels, its fine-band energy, its motion support), the two keys side by side; with the
    /// support, the fallback's keep weight and the plain dissolve of the unwarped keys.
    pub(super) fn part(&self, ua: &[f32], ub: &[f32], t: f32) -> Result<WarpPart, ModelError> {
        if let Some(part) = self.gpu_part(Fields::Host(ua, ub), t) {
            return part;
        }
        let (h, w) = (self.a.h(), self.a.w());
        let hw = h * w;
        let side = |key_b: bool, u: &[f32]| {
            let planes = &self.carried[usize::from(key_b)];
            let mut moved = warp_cpu(PlanarRef::new(planes, planes.len() / hw, h, w), u).into_vec();
            let support = self.support.then(|| moved.split_off(moved.len() - hw));
            let energy = self.energy.then_some(moved);
            self.sample(key_b, u).map(|pixels| (pixels, energy, support))
        };
        let (side_a, side_b) = rayon::join(|| side(false, ua), || side(true, ub));
        let ((pa, ea, ga), (pb, eb, gb)) = (side_a?, side_b?);
        let fallback = ga.zip(gb).map(|(ga, gb)| {
            let mix = |p: &[f32], q: &[f32]| -> Vec<f32> { p.iter().zip(q).map(|(p, q)| (1.0 - t) * p + t * q).collect() };
            rayon::join(|| mix(&ga, &gb), || mix(self.a.data(), self.b.data()))
        });
        Ok(WarpPart { a: pa, b: pb, t, keep_texture: self.keep_texture, energy: ea.zip(eb), fallback, blended: None })
    }

    /// Whether [`Keys::gpu_part`] draws on the GPU.
    pub(super) fn on_gpu(&self) -> bool {
        self.gpu.is_some() && self.backend.context().is_some()
    }

    /// [`Keys::part`] drawn on the GPU, where the keys are resident there (`None` elsewhere).
    pub(super) fn gpu_part(&self, fields: Fields<'_>, t: f32) -> Option<Result<WarpPart, ModelError>> {
        let (gpu, ctx) = (self.gpu.as_ref()?, self.backend.context()?);
        Some(gpu.part(ctx, fields, t).map_err(gpu_err).map(|drawn| {
            let (c, h, w) = (self.a.c(), self.a.h(), self.a.w());
            let (a, b) = (Planar::new(drawn.a, c, h, w), Planar::new(drawn.b, c, h, w));
            WarpPart { a, b, t, keep_texture: self.keep_texture, energy: None, fallback: None, blended: Some(drawn.blend) }
        }))
    }
}
