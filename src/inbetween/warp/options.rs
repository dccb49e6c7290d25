//! The warp method's options: where the motion comes from ([`Motion`], each motion with its own
//! options, [`FlowMotion`] and [`ManifoldMotion`]), how the keys are resampled ([`Sampling`]) and
//! blended ([`WarpOptions`]). An option that means something for one motion only lives in that
//! motion's variant, so no combination that would ignore it can be written.

/// How the warp method moves, resamples and blends the keys. The default: flow motion with the
/// manifold's bend (the flow between the keys at half resolution, [`KeyFlow::Fast`]) along the
/// footage's tangents at keys of one clip stretch, cubic B-spline sampling and the
/// texture-preserving blend: the combination that measured best against DIS flow on the held-out
/// gaps of three recordings, at close to the true frames' sharpness. Why each option is on or off:
/// `docs/methods.md`; the figures: `docs/results.md`.
///
/// Stored as it is in a project file (`crate::project`): every field explicitly, no serde
/// defaults, so that a change of [`Default`] never changes what a saved project renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct WarpOptions {
    /// Where the motion between the keys comes from, with that motion's own options (see
    /// [`along_with`](super::along_with)).
    pub motion: Motion,
    /// How the keys are resampled.
    pub sampling: Sampling,
    /// Blend the two warped keys so that their fine texture keeps its energy where they
    /// disagree ([`preserving_blend`](crate::synth::texture::preserving_blend)) instead of the
    /// plain blend, which halves it.
    pub keep_texture: bool,
    /// Correct the blend by the model's refiner ρ when it has one
    /// ([`crate::model::refiner`]).
    pub refiner: bool,
}

impl Default for WarpOptions {
    fn default() -> Self {
        Self { motion: Motion::default(), sampling: Sampling::Bspline, keep_texture: true, refiner: true }
    }
}

impl WarpOptions {
    /// The paper's warp: the manifold's field, unrefined, bilinear, the plain blend, no ρ.
    pub const PLAIN: Self = Self {
        motion: Motion::Manifold(ManifoldMotion { refine: None }),
        sampling: Sampling::Bilinear,
        keep_texture: false,
        refiner: false,
    };

    /// The DIS parameters of the warp's flows ([`Motion::key_flow`]; a motion that computes
    /// none ignores them).
    pub fn flow_params(&self) -> crate::synth::flow::FlowParams {
        self.motion.key_flow().unwrap_or_default().params()
    }
}

/// Where the warp method's motion between the keys comes from, with that motion's options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Optical flow between the two keys (DIS both ways, forward-splatted to the in-between, or
    /// Super SloMo's intermediate flows as the flow method), bent by the manifold where the
    /// path through Z leaves the straight line: robust where the manifold has not learned the
    /// motion, and one pair of flows per segment.
    Flow(FlowMotion),
    /// The manifold's field x(t) − x(key) itself (the paper's warp), optionally refined by a
    /// flow between the two warped keys per in-between.
    Manifold(ManifoldMotion),
}

impl Default for Motion {
    fn default() -> Self {
        Self::Flow(FlowMotion::default())
    }
}

impl Motion {
    /// `kind` with its own defaults.
    pub fn of(kind: MotionKind) -> Self {
        match kind {
            MotionKind::Flow => Self::Flow(FlowMotion::default()),
            MotionKind::Manifold => Self::Manifold(ManifoldMotion::default()),
        }
    }

    /// Which motion this is.
    pub fn kind(&self) -> MotionKind {
        match self {
            Self::Flow(_) => MotionKind::Flow,
            Self::Manifold(_) => MotionKind::Manifold,
        }
    }

    /// How the motion's DIS flows are computed: the flow motion's between the keys, the
    /// refined manifold's between the two warped keys; `None` for the unrefined manifold, which
    /// computes no flow.
    pub fn key_flow(&self) -> Option<KeyFlow> {
        match self {
            Self::Flow(m) => Some(m.key_flow),
            Self::Manifold(m) => m.refine,
        }
    }
}

/// The options of [`Motion::Flow`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct FlowMotion {
    /// How the flows between the two keys are computed.
    pub key_flow: KeyFlow,
    /// The in-between's flows to the keys by forward splatting of the keys' flows
    /// ([`splatted_flows`](crate::inbetween::flow::splatted_flows)) instead of Super SloMo's
    /// approximation, which is wrong by the motion itself at the edges of whatever moves. On by
    /// default: on held-out gaps of three recordings it measured about level or better, and
    /// sharper on all three (`docs/methods.md`).
    pub splat: bool,
    /// Where the keys' flow is not borne out by their pixels
    /// ([`motion_support`](crate::inbetween::trust::motion_support)), fall back towards the
    /// plain dissolve of the keys, pixel by pixel, instead of moving things along a motion
    /// nothing supports. On by default: on held-out gaps of three recordings it gains most on
    /// the clip with the most motion and is about level on the others (`docs/methods.md`). A
    /// model with the refiner ρ blends by ρ instead.
    pub fallback: bool,
    /// Keys that are frames of one clip segment are left and reached the way the footage moves
    /// at them ([`crate::inbetween::tangents`]), instead of on the straight line between them.
    pub tangents: bool,
}

impl Default for FlowMotion {
    fn default() -> Self {
        Self { key_flow: KeyFlow::Fast, splat: true, fallback: true, tangents: true }
    }
}

/// The options of [`Motion::Manifold`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ManifoldMotion {
    /// Refine the manifold's alignment of the two keys by the DIS flow between them, computed
    /// as this says (see [`along_with`](super::along_with)); `None`: the paper's warp, unrefined.
    /// On (fast) by default: it fixes fast motion the field never learned.
    pub refine: Option<KeyFlow>,
}

impl Default for ManifoldMotion {
    fn default() -> Self {
        Self { refine: Some(KeyFlow::Fast) }
    }
}

/// Which motion the warp takes, without its options: the command line's `--motion` and the
/// inspector's choice ([`Motion::of`] gives it with its defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum)]
pub enum MotionKind {
    /// Optical flow between the keys, bent by the manifold off the straight line (`Motion::Flow`).
    #[default]
    Flow,
    /// The manifold's own field, the paper's warp (`Motion::Manifold`).
    Manifold,
}

impl MotionKind {
    pub const ALL: [MotionKind; 2] = [MotionKind::Flow, MotionKind::Manifold];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Flow => "flow",
            Self::Manifold => "manifold",
        }
    }

    /// The name an artist reads in the inspector.
    pub fn label(self) -> &'static str {
        match self {
            Self::Flow => "flow + manifold bend",
            Self::Manifold => "manifold field",
        }
    }
}

/// How the warp resamples the keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// The paper's (and the training loss's); on the warp's backend (GPU or CPU).
    #[default]
    Bilinear,
    /// Catmull–Rom: sharper at fractional offsets; on the CPU.
    Bicubic,
    /// Cubic B-spline interpolation (prefiltered): sharper still; on the CPU.
    Bspline,
}

impl Sampling {
    pub const ALL: [Sampling; 3] = [Sampling::Bilinear, Sampling::Bicubic, Sampling::Bspline];

    /// The command-line (and file) name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bilinear => "bilinear",
            Self::Bicubic => "bicubic",
            Self::Bspline => "bspline",
        }
    }

    /// The name an artist reads in the inspector.
    pub fn label(self) -> &'static str {
        match self {
            Self::Bilinear => "bilinear",
            Self::Bicubic => "bicubic",
            Self::Bspline => "B-spline",
        }
    }
}

/// How the warp method computes the flows between its keys (and, with the manifold's motion,
/// between the two warped keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum KeyFlow {
    /// At half resolution, upsampled (`FlowParams::between_keys`): searched on a quarter of the
    /// pixels, as accurate on held-out gaps of three recordings (`docs/methods.md`).
    #[default]
    Fast,
    /// At full resolution with ten refinement iterations (`FlowParams::default`), the flow
    /// method's and the one before.
    Fine,
}

impl KeyFlow {
    pub const ALL: [KeyFlow; 2] = [KeyFlow::Fast, KeyFlow::Fine];

    /// The DIS parameters.
    pub fn params(self) -> crate::synth::flow::FlowParams {
        match self {
            Self::Fast => crate::synth::flow::FlowParams::between_keys(),
            Self::Fine => crate::synth::flow::FlowParams::default(),
        }
    }

    /// The name an artist reads in the inspector.
    pub fn label(self) -> &'static str {
        match self {
            Self::Fast => "fast flow",
            Self::Fine => "fine flow",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stored layout: the motion by its command-line name carrying its own options, the
    /// key flow by name, the unrefined manifold as a null refine; every value round-trips.
    #[test]
    fn the_options_are_stored_with_the_motions_own_fields_and_round_trip() {
        let fine =
            WarpOptions { motion: Motion::Flow(FlowMotion { key_flow: KeyFlow::Fine, ..FlowMotion::default() }), ..WarpOptions::default() };
        let text = serde_json::to_string(&fine).unwrap_or_default();
        assert!(text.contains(r#""motion":{"flow":{"key_flow":"fine","splat":true"#), "{text}");
        let plain = serde_json::to_string(&WarpOptions::PLAIN).unwrap_or_default();
        assert!(plain.contains(r#""motion":{"manifold":{"refine":null}}"#), "{plain}");
        for opts in [fine, WarpOptions::PLAIN, WarpOptions::default(), WarpOptions { motion: Motion::of(MotionKind::Manifold), ..fine }] {
            let text = serde_json::to_string(&opts).unwrap_or_default();
            assert_eq!(serde_json::from_str::<WarpOptions>(&text).ok(), Some(opts), "{text}");
        }
        // No field is filled in from a default: a file without one is refused.
        let mut value = serde_json::to_value(WarpOptions::default()).unwrap_or_default();
        value.as_object_mut().map(|fields| fields.remove("keep_texture"));
        assert!(serde_json::from_value::<WarpOptions>(value).is_err());
    }

    /// Fast is the medium preset's half-resolution search with the default's smoothness; fine
    /// is the full-resolution default. The flows are the motion's: the flow motion's key flow,
    /// the refined manifold's refining flow.
    #[test]
    fn key_flow_params() {
        let (fast, fine) = (KeyFlow::Fast.params(), KeyFlow::Fine.params());
        assert_eq!((fast.finest_level, fast.alpha), (1, fine.alpha));
        assert_eq!(fine, crate::synth::flow::FlowParams::default());
        assert_eq!(WarpOptions::default().flow_params(), fast);
        let refined_fine = WarpOptions { motion: Motion::Manifold(ManifoldMotion { refine: Some(KeyFlow::Fine) }), ..WarpOptions::PLAIN };
        assert_eq!(refined_fine.flow_params(), fine);
        assert_eq!(WarpOptions::PLAIN.motion.key_flow(), None);
        assert_eq!(Motion::of(MotionKind::Flow), Motion::default());
        assert!(MotionKind::ALL.iter().all(|&k| Motion::of(k).kind() == k));
    }
}
