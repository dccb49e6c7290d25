//! The `chad bench*` commands: figures measured outside the test suite, each with its command
//! (`docs/results.md` holds the current ones). Kept apart from `cli`, which holds the user's
//! commands; both are the binary's application edge (clap, `anyhow`).
//! - [`step`]: `chad bench step|interp|memory|flow`, timings on synthetic data;
//! - [`paths`]: `chad bench-paths`, path kinds on keys far apart;
//! - [`far`]: `chad bench-far`, far keys against the clip's own footage;
//! - [`synth`]: `chad bench-synth`, methods on held-out gaps, and synthesis stage by stage;
//! - [`pose`]: `chad bench-pose`, the pose solver;
//! - [`report`]: prose or one JSON object per figure; [`stats`]: means, errors, percentiles.

pub mod far;
pub mod paths;
pub mod pose;
pub mod report;
pub mod stats;
pub mod step;
pub mod synth;
