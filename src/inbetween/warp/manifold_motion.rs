//! The manifold motion ([`Motion::Manifold`](super::Motion::Manifold)), the paper's warp: each key
//! moves by the manifold's own field, u_key = x(z(t)) − x(z_key). The keys' fields are decoded
//! once per segment ([`ManifoldSetup`]); each in-between's part ([`manifold_frame`]) takes its
//! own field and, refined, meets the two warped keys part way along the DIS flow between them.

use super::keys::Keys;
use super::{compose, gpu_err, WarpPart};
use crate::model::ModelError;
use crate::synth::flow::{dis_flow, FlowParams};

/// What the manifold motion computes once per segment.
pub(super) struct ManifoldSetup<'a> {
    pub(super) keys: Keys<'a>,
    /// x(z_A) then x(z_B) (`2 × res × res` each).
    key_fields: Vec<f32>,
    /// The DIS parameters of the refining flow between the two warped keys; `None`: unrefined.
    refine: Option<FlowParams>,
}

impl<'a> ManifoldSetup<'a> {
    /// The setup of `keys` whose decoded fields are `key_fields` (x(z_A) then x(z_B)).
    pub(super) fn new(keys: Keys<'a>, key_fields: Vec<f32>, refine: Option<FlowParams>) -> Self {
        Self { keys, key_fields, refine }
    }
}

/// The part of the in-between at `t` whose decoded field is `field` (x(z(t)), `2 × res × res`).
/// Refined: the DIS flow r from W_A to W_B (the keys warped by the manifold) measures what the
/// field got wrong, and the keys meet part way, W_A(p − t·r(p)) and W_B(p + (1 − t)·r(p)), the
/// shift composed with each key's field so that a key is still resampled once.
///
/// # Errors
/// GPU warp failures.
pub(super) fn manifold_frame(setup: &ManifoldSetup, t: f32, field: &[f32]) -> Result<WarpPart, ModelError> {
    let keys = &setup.keys;
    if t == 0.0 || t == 1.0 {
        return Ok(keys.key_part(t));
    }
    let (res, fsize) = (keys.res, 2 * keys.res * keys.res);
    let (xa, xb) = (&setup.key_fields[..fsize], &setup.key_fields[fsize..2 * fsize]);
    let ua: Vec<f32> = field.iter().zip(xa).map(|(p, q)| p - q).collect();
    let ub: Vec<f32> = field.iter().zip(xb).map(|(p, q)| p - q).collect();
    let (ua, ub) = match &setup.refine {
        Some(flow) => {
            let backend = keys.backend;
            let wa = backend.warp(keys.a.view(), &ua, (res, res)).map_err(gpu_err)?;
            let wb = backend.warp(keys.b.view(), &ub, (res, res)).map_err(gpu_err)?;
            let r = dis_flow(wa.view(), wb.view(), flow);
            let scaled = |k: f32| -> Vec<f32> { r.iter().map(|v| k * v).collect() };
            (compose(backend, &ua, &scaled(-t), res)?, compose(backend, &ub, &scaled(1.0 - t), res)?)
        }
        None => (ua, ub),
    };
    keys.part(&ua, &ub, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::Backend;
    use crate::image_buf::warp_cpu;
    use crate::inbetween::warp::WarpOptions;
    use crate::inbetween::Span;
    use crate::keys::Key;

    /// One in-between from the manifold motion's setup alone, with made-up fields instead of a
    /// decoder: unrefined, each key moves by the in-between's field minus its own (here a
    /// constant 1.5 px right for A, 2 px down for B), sampled as the options say; the keys
    /// at t = 0 and 1.
    #[test]
    fn a_manifold_frame_moves_each_key_by_the_field_minus_its_own() {
        let res = 16;
        let hw = res * res;
        let pixels = |k: usize| (0..3 * hw).map(|i| ((i * k) % 251) as u8).collect::<Vec<u8>>();
        let (a, b) = (Key::new(pixels(7), Vec::new()), Key::new(pixels(13), Vec::new()));
        let span = Span { a: &a, b: &b, codes: &[], ts: &[] };
        let cpu = Backend::Cpu;
        let plane = |v: f32| vec![v; hw];
        // x_A = (−1.5, 0), x_B = (0, −2), x(t) = 0.
        let key_fields = [plane(-1.5), plane(0.0), plane(0.0), plane(-2.0)].concat();
        let setup = ManifoldSetup::new(Keys::new(&span, res, &cpu, &WarpOptions::PLAIN), key_fields, None);
        let field = vec![0.0; 2 * hw];
        for t in [0.0, 1.0] {
            let part = manifold_frame(&setup, t, &field).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((part.a, part.b), (setup.keys.a.clone(), setup.keys.b.clone()));
        }
        let part = manifold_frame(&setup, 0.4, &field).unwrap_or_else(|e| panic!("{e}"));
        let (ua, ub) = ([plane(1.5), plane(0.0)].concat(), [plane(0.0), plane(2.0)].concat());
        assert_eq!(part.a, warp_cpu(setup.keys.a.view(), &ua));
        assert_eq!(part.b, warp_cpu(setup.keys.b.view(), &ub));
        assert!((part.t, part.keep_texture, part.fallback.is_none()) == (0.4, false, true));
    }
}
