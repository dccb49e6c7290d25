//! The flow motion ([`Motion::Flow`](super::Motion::Flow)): DIS flows both ways between the
//! keys, computed once per segment with everything else the segment's in-betweens share
//! ([`FlowSetup`]), and each in-between's part from them ([`flow_frame`]): the in-between's
//! flows to the keys, by forward splatting or Super SloMo's approximation, on the straight line
//! or the footage's tangents, after the path's bend.

use super::keys::Keys;
use super::{compose, gpu_err, FlowMotion, WarpPart};
use crate::gpu::{Fields, GpuSplatKeys};
use crate::image_buf::resample::{upsample, upsample_field};
use crate::inbetween::flow::{curved_intermediate_flows, curved_splatted_flows, intermediate_flows, match_weights, splatted_flows};
use crate::inbetween::tangents::Tangents;
use crate::inbetween::trust::motion_support;
use crate::inbetween::Span;
use crate::model::ModelError;
use crate::synth::flow::{dis_flow, FlowParams};

/// What the flow motion computes once per segment.
pub(super) struct FlowSetup<'a> {
    /// The keys, carrying their motion support where the motion falls back.
    pub(super) keys: Keys<'a>,
    /// F₀₁ (from A towards B) and F₁₀.
    flows: (Vec<f32>, Vec<f32>),
    /// Splatting's match weights of each key's pixels (with `splat`).
    match_weights: Option<(Vec<f32>, Vec<f32>)>,
    /// The keys' paths' end tangents from the footage around them (with `tangents`, where the
    /// keys have footage).
    tangents: Option<Tangents>,
    /// The flows and match weights resident on the GPU, where the splats are drawn there (on
    /// [`crate::gpu::Backend::Gpu`]).
    gpu_splat: Option<GpuSplatKeys>,
}

impl<'a> FlowSetup<'a> {
    /// The flows between the keys of `span` (DIS by `flow`) and what `motion` builds on them:
    /// computed once, then kept ([`Shared`]) for the next set-up of the same keys.
    pub(super) fn new(keys: Keys<'a>, span: &Span, motion: &FlowMotion, flow: &FlowParams) -> Self {
        let shared = Shared::of(&keys, span, motion, flow);
        let Shared { flows: (f01, f10), match_weights, tangents, support } = (*shared).clone();
        let keys = match support {
            Some(support) => keys.with_support(support),
            None => keys,
        };
        let res = keys.res;
        let gpu_splat = match (keys.backend.context(), &match_weights) {
            (Some(ctx), Some((w01, w10))) => GpuSplatKeys::new(&ctx.device, (&f01, &f10), (w01, w10), (res, res))
                .map_err(|e| crate::gpu::fell_back("hold the splat's keys", &e))
                .ok(),
            _ => None,
        };
        Self { keys, flows: (f01, f10), match_weights, tangents, gpu_splat }
    }
}

/// What a flow set-up computes on the CPU from its two keys alone: their flows both ways, the
/// splat's match weights, the footage's tangents and the keys' motion support. A segment's
/// preview at the model's size, its viewer-size pass, its export and detail transfer's two
/// passes all set up the same keys, so the last [`KEPT`] of these are kept on each thread (the
/// worker's, the command line's), by a fingerprint of everything they are computed from, and
/// each is computed once.
#[derive(Clone)]
struct Shared {
    flows: (Vec<f32>, Vec<f32>),
    match_weights: Option<(Vec<f32>, Vec<f32>)>,
    tangents: Option<Tangents>,
    support: Option<(Vec<f32>, Vec<f32>)>,
}

/// Set-ups kept per thread (about 1 MB each at 128², 4 MB at 256²).
const KEPT: usize = 8;

/// Kept set-ups by fingerprint, newest last, and how many were computed (not found kept).
type Kept = (std::collections::VecDeque<(u64, std::rc::Rc<Shared>)>, usize);

thread_local! {
    static SHARED: std::cell::RefCell<Kept> = const { std::cell::RefCell::new((std::collections::VecDeque::new(), 0)) };
}

impl Shared {
    /// The kept set-up of these keys, or a new one computed (and kept).
    fn of(keys: &Keys, span: &Span, motion: &FlowMotion, flow: &FlowParams) -> std::rc::Rc<Self> {
        let id = fingerprint(keys, span, motion, flow);
        let found = SHARED.with_borrow(|(kept, _)| kept.iter().find(|(k, _)| *k == id).map(|(_, s)| s.clone()));
        if let Some(shared) = found {
            return shared;
        }
        let shared = std::rc::Rc::new(Self::compute(keys, span, motion, flow));
        SHARED.with_borrow_mut(|(kept, computed)| {
            if kept.len() == KEPT {
                kept.pop_front();
            }
            kept.push_back((id, shared.clone()));
            *computed += 1;
        });
        shared
    }

    fn compute(keys: &Keys, span: &Span, motion: &FlowMotion, flow: &FlowParams) -> Self {
        let (fa, fb) = (keys.a.view(), keys.b.view());
        // The two directions side by side (most of DIS runs on one thread).
        let (f01, f10) = rayon::join(|| dis_flow(fa, fb, flow), || dis_flow(fb, fa, flow));
        let match_weights = motion.splat.then(|| rayon::join(|| match_weights(fa, fb, &f01), || match_weights(fb, fa, &f10)));
        let tangents = motion.tangents.then(|| Tangents::of(span.a, span.b, (fa, fb), (&f01, &f10), flow)).flatten();
        let support = motion.fallback.then(|| rayon::join(|| motion_support(fa, fb, &f01), || motion_support(fb, fa, &f10)));
        Self { flows: (f01, f10), match_weights, tangents, support }
    }
}

/// What a [`Shared`] set-up is computed from: the keys' pixels (as the set-up reads them), the
/// footage around each key (the tangents'), the motion's options and the flows' parameters.
fn fingerprint(keys: &Keys, span: &Span, motion: &FlowMotion, flow: &FlowParams) -> u64 {
    use crate::hash::{fingerprint, fnv1a_continue as more};
    let mut h = fingerprint(bytemuck::cast_slice(keys.a.data()));
    h = more(h, bytemuck::cast_slice(keys.b.data()));
    h = more(h, &[keys.a.h() as u64, keys.a.w() as u64].map(u64::to_le_bytes).concat());
    for key in [span.a, span.b] {
        let Some(f) = &key.footage else {
            h = more(h, b"no footage");
            continue;
        };
        h = more(h, &[f.index as u64, u64::from(f.segment)].map(u64::to_le_bytes).concat());
        for n in [&f.before, &f.after] {
            match n {
                Some(n) => h = more(more(h, &(n.distance as u64).to_le_bytes()), &n.pixels),
                None => h = more(h, b"none"),
            }
        }
    }
    more(h, format!("{motion:?} {flow:?}").as_bytes())
}

/// How many flow set-ups this thread has computed (not found kept).
#[cfg(test)]
fn computed() -> usize {
    SHARED.with_borrow(|(_, n)| *n)
}

/// The part of the in-between at `t`, its motion bent by `bend` (x(z(t)) − x(line(t)), where the
/// path leaves the straight line): each key is sampled at p + d(p) + F_t→key(p + d(p)).
///
/// # Errors
/// GPU warp failures.
pub(super) fn flow_frame(setup: &FlowSetup, t: f32, bend: Option<&[f32]>) -> Result<WarpPart, ModelError> {
    let keys = &setup.keys;
    if t == 0.0 || t == 1.0 {
        return Ok(keys.key_part(t));
    }
    let res = keys.res;
    if let (None, Some(splat), Some(ctx), true) = (bend, &setup.gpu_splat, keys.backend.context(), keys.on_gpu()) {
        // On the straight line with everything on the GPU, the splatted flows stay there.
        let curved = setup.tangents.as_ref().map(|tg| tg.offsets(t, &setup.flows.0, &setup.flows.1));
        let curved = curved.as_ref().map(|(da, db)| (&da[..], &db[..]));
        let flows = ctx.splat.flows_to_buffer(&ctx.device, &ctx.queue, splat, curved, t).map_err(gpu_err)?;
        if let Some(part) = keys.gpu_part(Fields::Resident(&flows), t) {
            return part;
        }
    }
    let (ft0, ft1) = flows_to_keys(setup, t)?;
    let (ua, ub) = match bend {
        Some(bend) => (compose(keys.backend, &ft0, bend, res)?, compose(keys.backend, &ft1, bend, res)?),
        None => (ft0, ft1),
    };
    keys.part(&ua, &ub, t)
}

/// The in-between's flows to key A and key B at `t` (`2 × res × res` each, at the setup's
/// size): splatted or Super SloMo's, on the straight line or the footage's tangents. The splats
/// on the GPU where the setup has its flows there.
fn flows_to_keys(setup: &FlowSetup, t: f32) -> Result<(Vec<f32>, Vec<f32>), ModelError> {
    let (f01, f10) = (&setup.flows.0, &setup.flows.1);
    let res = setup.keys.res;
    let curved = setup.tangents.as_ref().map(|tg| tg.offsets(t, f01, f10));
    if let (Some(splat), Some(ctx)) = (&setup.gpu_splat, setup.keys.backend.context()) {
        let curved = curved.as_ref().map(|(da, db)| (&da[..], &db[..]));
        return ctx.splat.flows(&ctx.device, &ctx.queue, splat, curved, t).map_err(gpu_err);
    }
    Ok(match (&setup.match_weights, &curved) {
        (Some((w01, w10)), None) => splatted_flows(f01, f10, w01, w10, res, t),
        (None, None) => intermediate_flows(f01, f10, t),
        (Some((w01, w10)), Some((da, db))) => curved_splatted_flows((f01, f10), (da, db), (w01, w10), res, t),
        (None, Some((da, db))) => curved_intermediate_flows((f01, f10), (da, db), t),
    })
}

/// The keys at another size than the setup's (`full`, `h × w`, any shape), carrying the setup's
/// motion support resampled to them where the motion falls back.
pub(super) fn full_keys<'a>(setup: &FlowSetup, full: Keys<'a>) -> Keys<'a> {
    let (from, to) = ((setup.keys.res, setup.keys.res), (full.a.h(), full.a.w()));
    match setup.keys.support() {
        Some((a, b)) => full.with_support((upsample(a, from, to), upsample(b, from, to))),
        None => full,
    }
}

/// The part of the in-between at `t` drawn at the size of `full` ([`full_keys`]): the motion is
/// the setup's, computed at its own size (where the flows were tuned), its fields scaled up to
/// the keys' size; the pixels, keep texture's energies and the fallback's dissolve are the
/// full-size keys'. On the straight line only (no bend).
///
/// # Errors
/// GPU warp failures.
pub(super) fn sized_frame(setup: &FlowSetup, full: &Keys, t: f32) -> Result<WarpPart, ModelError> {
    if t == 0.0 || t == 1.0 {
        return Ok(full.key_part(t));
    }
    let (ft0, ft1) = flows_to_keys(setup, t)?;
    let (from, to) = ((setup.keys.res, setup.keys.res), (full.a.h(), full.a.w()));
    full.part(&upsample_field(&ft0, from, to), &upsample_field(&ft1, from, to), t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::Backend;
    use crate::image_buf::warp_cpu;
    use crate::inbetween::warp::{Sampling, WarpOptions};
    use crate::keys::Key;

    /// A textured square at `x0` on grey, `res × res` RGB u8.
    fn square(res: usize, x0: usize) -> Vec<u8> {
        let mut out = vec![100u8; 3 * res * res];
        for y in 8..20 {
            for x in x0..x0 + 12 {
                for c in 0..3 {
                    out[3 * (y * res + x) + c] = (40 + 17 * ((x + 2 * y + c) % 9)) as u8;
                }
            }
        }
        out
    }

    /// One in-between from the flow motion's setup alone, with no model: the keys at t = 0 and
    /// 1, Super SloMo's flows warping each key at t, and a zero bend changing nothing.
    #[test]
    fn a_flow_frame_is_the_keys_warped_by_the_setups_flows() {
        let res = 32;
        let (a, b) = (Key::new(square(res, 6), Vec::new()), Key::new(square(res, 10), Vec::new()));
        let span = Span { a: &a, b: &b, codes: &[], ts: &[] };
        let cpu = Backend::Cpu;
        let opts = WarpOptions { sampling: Sampling::Bilinear, keep_texture: false, ..WarpOptions::default() };
        let motion = FlowMotion { splat: false, fallback: false, tangents: false, ..FlowMotion::default() };
        let setup = FlowSetup::new(Keys::new(&span, res, &cpu, &opts), &span, &motion, &FlowParams::default());
        for t in [0.0, 1.0] {
            let part = flow_frame(&setup, t, None).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((part.a, part.b), (setup.keys.a.clone(), setup.keys.b.clone()));
        }
        let t = 0.25;
        let part = flow_frame(&setup, t, None).unwrap_or_else(|e| panic!("{e}"));
        let (ft0, ft1) = intermediate_flows(&setup.flows.0, &setup.flows.1, t);
        assert_eq!(part.a, warp_cpu(setup.keys.a.view(), &ft0));
        assert_eq!(part.b, warp_cpu(setup.keys.b.view(), &ft1));
        assert!(part.fallback.is_none() && part.energy.is_none());
        let zero = vec![0.0; 2 * res * res];
        let bent = flow_frame(&setup, t, Some(&zero)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((bent.a, bent.b), (part.a, part.b));
    }

    /// A field scaled up: a constant motion is the same motion in the larger frame's pixels
    /// (each axis by its own factor), a ramp stays a ramp between the pixel centres, and the
    /// same size is the field itself.
    #[test]
    fn an_upsampled_field_moves_the_same_in_larger_pixels() {
        let (h, w) = (4, 6);
        let mut f = vec![1.0; h * w];
        f.extend(vec![-2.0; h * w]);
        let up = upsample_field(&f, (h, w), (8, 18));
        assert!(up[..8 * 18].iter().all(|&v| (v - 3.0).abs() < 1e-6) && up[8 * 18..].iter().all(|&v| (v + 4.0).abs() < 1e-6));
        assert_eq!(upsample_field(&f, (h, w), (h, w)), f);
        // A ramp along x (value = column): output pixel centre o maps to (o + 0.5)/2 − 0.5.
        let ramp: Vec<f32> = (0..2 * h * w).map(|i| (i % w) as f32).collect();
        let up = upsample(&ramp, (h, w), (8, 12));
        for (o, &got) in up.iter().enumerate().take(12) {
            let want = ((o as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, 5.0);
            assert!((got - want).abs() < 1e-5, "{o}: {got} vs {want}");
        }
    }

    /// A second set-up of the same keys is the first one kept, not computed again, and draws the
    /// same part; other keys, or other options, compute their own.
    #[test]
    fn a_second_setup_of_the_same_keys_is_kept_not_computed() {
        let res = 32;
        let (a, b) = (Key::new(square(res, 6), Vec::new()), Key::new(square(res, 10), Vec::new()));
        let span = Span { a: &a, b: &b, codes: &[], ts: &[] };
        let (cpu, opts, motion, flow) = (Backend::Cpu, WarpOptions::default(), FlowMotion::default(), FlowParams::default());
        let setup = |span: &Span, motion: &FlowMotion| FlowSetup::new(Keys::new(span, res, &cpu, &opts), span, motion, &flow);
        let part = |s: &FlowSetup| flow_frame(s, 0.5, None).unwrap_or_else(|e| panic!("{e}")).blend();
        let n = computed();
        let first = setup(&span, &motion);
        assert_eq!(computed(), n + 1);
        let again = setup(&span, &motion);
        assert_eq!(computed(), n + 1, "the same keys are set up once");
        assert_eq!(part(&first), part(&again));
        assert_eq!(first.flows, again.flows);
        let moved = Key::new(square(res, 12), Vec::new());
        setup(&Span { b: &moved, ..span }, &motion);
        assert_eq!(computed(), n + 2, "other keys compute their own");
        setup(&span, &FlowMotion { splat: false, ..motion });
        assert_eq!(computed(), n + 3, "other options compute their own");
        // What is computed is what a set-up computed afresh gives.
        let fresh = Shared::compute(&Keys::new(&span, res, &cpu, &opts), &span, &motion, &flow);
        assert_eq!(
            (fresh.flows, fresh.match_weights, fresh.support),
            (first.flows.clone(), first.match_weights.clone(), first.keys.support().map(|(a, b)| (a.to_vec(), b.to_vec())))
        );
    }

    /// With the fallback, the setup carries each key's motion support and the part mixes with
    /// the dissolve of the unwarped keys.
    #[test]
    fn the_fallback_setup_gives_each_frame_its_keep_weight_and_dissolve() {
        let res = 32;
        let (a, b) = (Key::new(square(res, 6), Vec::new()), Key::new(square(res, 10), Vec::new()));
        let span = Span { a: &a, b: &b, codes: &[], ts: &[] };
        let cpu = Backend::Cpu;
        let opts = WarpOptions::default();
        let setup = FlowSetup::new(Keys::new(&span, res, &cpu, &opts), &span, &FlowMotion::default(), &FlowParams::default());
        let part = flow_frame(&setup, 0.5, None).unwrap_or_else(|e| panic!("{e}"));
        let (keep, dissolve) = part.fallback.unwrap_or_default();
        assert_eq!((keep.len(), dissolve.len()), (res * res, 3 * res * res));
        assert!(keep.iter().all(|k| (0.0..=1.0).contains(k)));
        let mean: Vec<f32> = setup.keys.a.iter().zip(&setup.keys.b).map(|(p, q)| 0.5 * p + 0.5 * q).collect();
        assert_eq!(dissolve, mean);
        assert!(part.energy.is_some(), "keep texture's targets are carried too");
    }
}
