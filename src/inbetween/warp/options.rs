//! The warp method's options: where the motion comes from ([`Motion`]), how the keys are
//! resampled ([`Sampling`]) and blended ([`WarpOptions`]).

/// How the warp method moves, resamples and blends the keys. The default: flow motion with the
/// manifold's bend (the flow between the keys at half resolution, [`KeyFlow::Fast`]) along the
/// footage's tangents at keys of one clip stretch, cubic B-spline sampling and the
/// texture-preserving blend: the combination that measured best against DIS flow on the held-out
/// gaps of three recordings, at close to the true frames' sharpness. Why each option is on or off:
/// `docs/methods.md`; the figures: `docs/results.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct WarpOptions {
    /// Where the motion between the keys comes from (see [`along_with`](super::along_with)).
    pub motion: Motion,
    /// With [`Motion::Manifold`]: refine the manifold's alignment of the two keys by optical
    /// flow (see [`along_with`](super::along_with)).
    pub refine: bool,
    /// How the keys are resampled.
    pub sampling: Sampling,
    /// Correct the blend by the model's refiner ρ when it has one
    /// ([`crate::model::refiner`]).
    pub refiner: bool,
    /// Blend the two warped keys so that their fine texture keeps its energy where they
    /// disagree ([`preserving_blend`](crate::synth::texture::preserving_blend)) instead of the plain blend, which halves it.
    pub keep_texture: bool,
    /// With [`Motion::Flow`]: the in-between's flows to the keys by forward splatting of the
    /// keys' flows ([`splatted_flows`](crate::inbetween::flow::splatted_flows)) instead of Super SloMo's
    /// approximation, which is wrong by the motion itself at the edges of whatever moves. On by
    /// default: on held-out gaps of three recordings it measured about level or better, and
    /// sharper on all three (`docs/methods.md`).
    pub splat: bool,
    /// With [`Motion::Flow`]: where the keys' flow is not borne out by their pixels
    /// ([`motion_support`](crate::inbetween::trust::motion_support)), fall back towards the plain dissolve of the keys, pixel by pixel,
    /// instead of moving things along a motion nothing supports. On by default: on held-out gaps
    /// of three recordings it gains most on the clip with the most motion and is about level on
    /// the others (`docs/methods.md`). A model with the refiner ρ blends by ρ instead.
    pub fallback: bool,
    /// With [`Motion::Flow`]: how the flows between the two keys are computed ([`KeyFlow`]).
    pub key_flow: KeyFlow,
    /// With [`Motion::Flow`]: keys that are frames of one clip segment are left and reached the
    /// way the footage moves at them ([`crate::inbetween::tangents`]), instead of on the
    /// straight line between them.
    pub tangents: bool,
}

impl Default for WarpOptions {
    fn default() -> Self {
        Self {
            motion: Motion::Flow,
            refine: true,
            sampling: Sampling::Bspline,
            refiner: true,
            keep_texture: true,
            splat: true,
            fallback: true,
            key_flow: KeyFlow::Fast,
            tangents: true,
        }
    }
}

impl WarpOptions {
    /// The paper's warp: no refinement, bilinear.
    pub const PLAIN: Self = Self {
        motion: Motion::Manifold,
        refine: false,
        sampling: Sampling::Bilinear,
        refiner: false,
        keep_texture: false,
        splat: false,
        fallback: false,
        key_flow: KeyFlow::Fast,
        tangents: false,
    };

    /// The DIS parameters of the warp method's flows ([`KeyFlow::params`]).
    pub fn flow_params(&self) -> crate::synth::flow::FlowParams {
        self.key_flow.params()
    }
}

/// Where the warp method's motion between the keys comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Optical flow between the two keys (DIS both ways, forward-splatted to the in-between, or
    /// Super SloMo's intermediate flows as the flow method), bent by the manifold where the
    /// path through Z leaves the straight line: robust where the manifold has not learned the
    /// motion, and one pair of flows per segment.
    #[default]
    Flow,
    /// The manifold's field x(t) − x(key) itself (the paper's warp), optionally refined by a
    /// flow between the two warped keys per in-between (`refine`).
    Manifold,
}

impl Motion {
    pub const ALL: [Motion; 2] = [Motion::Flow, Motion::Manifold];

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
    /// At half resolution, upsampled ([`FlowParams::between_keys`](crate::synth::flow::FlowParams::between_keys)):
    /// searched on a quarter of the pixels, as accurate on held-out gaps of three recordings
    /// (`docs/methods.md`).
    #[default]
    Fast,
    /// At full resolution with ten refinement iterations ([`FlowParams::default`](crate::synth::flow::FlowParams)),
    /// the flow method's and the one before.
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

    /// Options saved before the key flow was a choice (no `key_flow` field) load with the
    /// default, fast flow; the choice round-trips under its command-line name.
    #[test]
    fn key_flow_defaults_for_older_files_and_round_trips() {
        let mut old = serde_json::to_value(WarpOptions::default()).unwrap_or_default();
        if let Some(fields) = old.as_object_mut() {
            assert!(fields.remove("key_flow").is_some());
            // Nor the footage's tangents: they load on, the default.
            assert!(fields.remove("tangents").is_some());
        }
        let loaded: WarpOptions = serde_json::from_value(old).unwrap_or(WarpOptions::PLAIN);
        assert_eq!(loaded, WarpOptions::default());
        assert_eq!(loaded.key_flow, KeyFlow::Fast);
        assert!(loaded.tangents);
        let fine = WarpOptions { key_flow: KeyFlow::Fine, ..WarpOptions::default() };
        let text = serde_json::to_string(&fine).unwrap_or_default();
        assert!(text.contains("\"key_flow\":\"fine\""), "{text}");
        assert_eq!(serde_json::from_str::<WarpOptions>(&text).ok(), Some(fine));
    }

    /// Fast is the medium preset's half-resolution search with the default's smoothness; fine
    /// is the full-resolution default.
    #[test]
    fn key_flow_params() {
        let (fast, fine) = (KeyFlow::Fast.params(), KeyFlow::Fine.params());
        assert_eq!((fast.finest_level, fast.alpha), (1, fine.alpha));
        assert_eq!(fine, crate::synth::flow::FlowParams::default());
        assert_eq!(WarpOptions::default().flow_params(), fast);
    }
}
