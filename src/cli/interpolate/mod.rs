//! `chad interpolate`: in-betweens from one keyframe to another, or through many keyframes
//! with output times (`--keys`), along straight, spline or manifold paths with easing;
//! written as PNGs.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use chad::gpu::{Backend, GpuContext};
use chad::inbetween::warp::{FlowMotion, KeyFlow, ManifoldMotion, Motion, MotionKind, Sampling, WarpOptions};
use chad::inbetween::{Align, DetailParams, Method, Structure};
use chad::keys::{self, Keyframe};
use chad::model::Model;
use chad::path::{self, Ease, HopCost, KeyAt, ManifoldOptions, Pace, PathKind, Segment, TimedKey, Via, ViaAt};
use chad::pixels::{self, SequenceNames};

mod full_size;
mod untrained;

/// What drawing gives: every frame from the first key's time to the last (planar f32) with their
/// `(height, width)`, to be written; or, at the output size, frames already written one by one
/// ([`full_size::Output`]).
enum Drawn {
    Frames(Vec<Vec<f32>>, (usize, usize)),
    Written,
}

use untrained::{untrained, warn_truncated};

#[derive(Debug, Args)]
pub struct InterpolateArgs {
    /// The model file written by `chad train`. Without one, `--video` is drawn from directly
    /// (cropped and resampled by `--crop` and `--res`), by the methods that need no model: the
    /// warp on the straight line, flow and cross-fade.
    #[arg(long, required_unless_present = "video")]
    pub model: Option<PathBuf>,
    /// Without --model: the frames' side in pixels, as a model would be trained at.
    #[arg(long, conflicts_with = "model")]
    pub res: Option<u32>,
    /// Without --model: `full` (the whole frame, the default), `center` (largest centred
    /// square), `X,Y,SIZE[,MARGIN]` or `X,Y,WxH` (a rectangle), as for `chad train`.
    #[arg(long, conflicts_with = "model")]
    pub crop: Option<String>,
    /// First keyframe: a source frame number (the number in the file name for a folder of
    /// frames, the 0-based frame index for a video) or an image file.
    #[arg(long, requires_all = ["to", "frames"], conflicts_with_all = ["keys", "keys_file"])]
    pub from: Option<Keyframe>,
    /// Last keyframe, as for --from.
    #[arg(long, requires = "from")]
    pub to: Option<Keyframe>,
    /// Number of in-betweens (keyframes excluded); with --from/--to.
    #[arg(long, requires = "from")]
    pub frames: Option<usize>,
    /// Keyframes with output times, `KEY@TIME,…` (e.g. `12@0,340@24,95@60`): KEY as for
    /// --from, TIME the output frame index, increasing. Writes every frame from the first
    /// key's time to the last, keys included (file 1 is the first key's time).
    #[arg(long, value_delimiter = ',', conflicts_with = "keys_file")]
    pub keys: Option<Vec<KeyAt>>,
    /// As --keys, from a file: one `KEY@TIME` per line, `#` starts a comment. A via column
    /// after the time (`12@0  200,215`) makes that key's segment pass those source frames.
    #[arg(long)]
    pub keys_file: Option<PathBuf>,
    /// SEGMENT:FRAME (repeatable, in order): segment SEGMENT (1 from the first key to the
    /// second) passes source frame FRAME (`1:200`; `1:2:120` for frame 120 of take 2), through
    /// the real frames between. Its path runs through the footage (or the manifold path with
    /// --path manifold). Needs --model.
    #[arg(long, value_name = "SEGMENT:FRAME")]
    pub via: Vec<ViaAt>,
    /// Path through Z for every segment: `auto` (per segment: `linear` for keys near each
    /// other in one stretch of the clip, `footage` for keys far apart), `linear` (straight
    /// line), `spline` (centripetal Catmull–Rom through all keys: no kink at interior keys),
    /// `manifold` (shortest path through the training frames' codes, smoothed: stays where the
    /// video has data) or `footage` (that path unsmoothed, drawn from the real frames it passes).
    #[arg(long, value_enum, default_value_t = PathKind::default())]
    pub path: PathKind,
    /// Footage paths: `even` (an even pace along the path, with --ease) or `filmed` (the pace
    /// the video moved at along it).
    #[arg(long, value_enum, default_value_t = ManifoldOptions::default().pace)]
    pub pace: Pace,
    /// Timing of every segment: `linear`, `ease-in`, `ease-out` or `ease-in-out`.
    #[arg(long, value_enum, default_value_t = Ease::default())]
    pub ease: Ease,
    /// Manifold paths: how strongly the path is smoothed away from the training codes it
    /// passes: 0 goes through them (may zig-zag), larger values are smoother and straighter
    /// (a single corner moves 2S/(1+2S) of the way to its neighbours' midpoint).
    #[arg(long, default_value_t = ManifoldOptions::default().smooth)]
    pub smooth: f64,
    /// Manifold paths: what the shortest path minimises: `distance` (total length in Z) or
    /// `squared` (sum of squared hops: many short hops, closer to the training codes).
    #[arg(long, value_enum, default_value_t = ManifoldOptions::default().cost)]
    pub hop_cost: HopCost,
    /// Manifold paths: neighbours per training code in the graph.
    #[arg(long, default_value_t = ManifoldOptions::default().neighbours)]
    pub neighbours: usize,
    /// Paths through the training frames (footage, manifold, `auto` on far keys), 0 to 1: 0
    /// (the default) passes as many real frames as --hop-cost asks; towards 1 the route is more
    /// direct, past fewer real frames, at a slower pace (1: the geodesic).
    #[arg(long, default_value_t = 0.0)]
    pub directness: f64,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// File-name prefix: files are `<PREFIX>_0001.png`, … in time order.
    #[arg(long, default_value = "frame")]
    pub prefix: String,
    /// With --from/--to: also write both keyframes (first and last file).
    #[arg(long, requires = "from")]
    pub include_keys: bool,
    /// How in-betweens are drawn: `warp` (the keyframes warped by the manifold's fields),
    /// `gan` (the generator's frames), `detail` (the warp's or the generator's frames, see
    /// --structure, with real detail from the keys and the nearest training frames, blended by
    /// --lambda), `flow` (optical flow between the keys) or `crossfade` (a plain dissolve).
    #[arg(long, value_enum, default_value_t = Method::default())]
    pub method: Method,
    /// Warp: where the motion comes from: `flow` (optical flow between the keys, bent by the
    /// manifold where the path through Z leaves the straight line; robust where the manifold
    /// has not learned the motion) or `manifold` (the manifold's own field, the paper's warp,
    /// refined by --refine). Each has options of its own below; giving one of the other
    /// motion's is an error.
    #[arg(long, value_enum, default_value_t = WarpOptions::default().motion.kind())]
    pub motion: MotionKind,
    /// Warp, --motion manifold only: refine the manifold's alignment of the two keys by optical
    /// flow (DIS between the warped keys, computed as --key-flow says): right on fast moves the
    /// learned field misses; `false` is the paper's warp. On by default.
    #[arg(long, action = clap::ArgAction::Set)]
    pub refine: Option<bool>,
    /// Warp: how the keys are resampled: `bilinear` (the paper's; on the GPU with --gpu),
    /// `bicubic` (Catmull–Rom) or `bspline` (cubic B-spline interpolation, the sharpest); the
    /// last two on the CPU.
    #[arg(long, value_enum, default_value_t = WarpOptions::default().sampling)]
    pub sampling: Sampling,
    /// Warp: blend the two warped keys so that their fine texture (skin, hair, grain) keeps
    /// its energy where they disagree, instead of the plain blend, which halves it mid-way.
    #[arg(long, action = clap::ArgAction::Set, default_value_t = WarpOptions::default().keep_texture)]
    pub keep_texture: bool,
    /// Warp, --motion flow only: the in-between's flows to the keys by forward splatting of the
    /// keys' flows, each pixel weighted by how well it matches the other key (true, the
    /// default), or by Super SloMo's blend of the flows at the in-between's own pixel (false, as
    /// `--method flow`).
    #[arg(long, action = clap::ArgAction::Set)]
    pub splat: Option<bool>,
    /// Warp, --motion flow only: where the keys' flow does not explain their difference (a
    /// wrong match, a change of appearance), fall back towards the plain dissolve, pixel by
    /// pixel. On by default.
    #[arg(long, action = clap::ArgAction::Set)]
    pub fallback: Option<bool>,
    /// Warp, with a flow to compute (--motion flow, or manifold with --refine): the flows
    /// between the keys (or the warped keys): `fast` (the default: at half resolution,
    /// upsampled: as accurate on held-out gaps, a quarter of the time) or `fine` (full
    /// resolution, as `--method flow`).
    #[arg(long, value_enum)]
    pub key_flow: Option<KeyFlow>,
    /// Warp, --motion flow only: keys that are frames of one stretch of the clip are left and
    /// reached the way the footage moves at them (the frames just outside the segment say how),
    /// on a curve, instead of on the straight line between them (`false`). On by default.
    #[arg(long, action = clap::ArgAction::Set)]
    pub tangents: Option<bool>,
    /// Detail transfer: λ of the screened-Poisson blend; small keeps more of the real frames'
    /// detail, large keeps more of the generated frame.
    #[arg(long, default_value_t = DetailParams::default().lambda)]
    pub lambda: f32,
    /// Detail transfer: weight of the data term (candidate vs generated frame) of the path.
    #[arg(long, default_value_t = DetailParams::default().alpha)]
    pub alpha: f32,
    /// Detail transfer: weight of the smoothness term (candidate vs previous candidate).
    #[arg(long, default_value_t = DetailParams::default().beta)]
    pub beta: f32,
    /// Detail transfer: candidate training frames per in-between (nearest in Z), besides the
    /// keys (0: the keys alone).
    #[arg(long, default_value_t = DetailParams::default().k)]
    pub k: usize,
    /// Detail transfer: align candidates by the `manifold`'s own field x(z) − x(z_s), or by
    /// optical `flow` (DIS). The manifold's field measured as well or better on held-out gaps and
    /// is much cheaper (one decoder pass instead of a flow per candidate).
    #[arg(long, value_enum, default_value_t = DetailParams::default().align)]
    pub align: Align,
    /// Detail transfer: the frame the detail goes onto, the `warp` in-between (no generator
    /// needed; the keys as the warp placed them are candidates too) or the generator's (`gan`).
    #[arg(long, value_enum, default_value_t = DetailParams::default().structure)]
    pub structure: Structure,
    /// Where the warps and the default in-between's per-pixel stages run: `off` (the CPU), `on`
    /// (a GPU adapter, or fail) or `auto` (a real GPU when one is found, else the CPU: a software
    /// adapter such as lavapipe is slower than the CPU and is passed over). The flows between the
    /// keys stay on the CPU. Results agree to f32 rounding (now and then a u8 step).
    #[arg(long, value_enum, default_value_t = GpuChoice::Off)]
    pub gpu: GpuChoice,
    /// The size of the output frames: `source` (the crop's own size and shape in the video), WxH
    /// of the crop's shape, N (NxN, a square crop) or `model` (the model's square); the keys
    /// taken from the source at that size. Without it, the source's size where the method, keys
    /// and paths can be drawn there (the default warp, the generator's frames and detail
    /// transfer onto either, on straight and footage paths), else the model's, with a note that
    /// says why.
    #[arg(long)]
    pub size: Option<full_size::OutputSize>,
    /// The training clip, if it is not where the model file says; without --model, the video
    /// to draw the in-betweens from.
    #[arg(long)]
    pub video: Option<PathBuf>,
}

impl InterpolateArgs {
    /// The detail-transfer settings the flags give.
    fn detail(&self) -> DetailParams {
        DetailParams::chosen(self.k, (self.alpha, self.beta, self.lambda), self.align, self.structure)
    }

    /// The warp settings the flags give: the chosen motion with its defaults, changed by the
    /// flags that apply to it.
    ///
    /// # Errors
    /// A flag of the other motion (`--splat` with `--motion manifold`, `--refine` with
    /// `--motion flow`), or `--key-flow` where no flow is computed.
    fn warp(&self) -> anyhow::Result<WarpOptions> {
        let motion = match self.motion {
            MotionKind::Flow => {
                anyhow::ensure!(self.refine.is_none(), "--refine applies to --motion manifold only (the flow motion is not refined)");
                let d = FlowMotion::default();
                Motion::Flow(FlowMotion {
                    key_flow: self.key_flow.unwrap_or(d.key_flow),
                    splat: self.splat.unwrap_or(d.splat),
                    fallback: self.fallback.unwrap_or(d.fallback),
                    tangents: self.tangents.unwrap_or(d.tangents),
                })
            }
            MotionKind::Manifold => {
                for (flag, given) in
                    [("--splat", self.splat.is_some()), ("--fallback", self.fallback.is_some()), ("--tangents", self.tangents.is_some())]
                {
                    anyhow::ensure!(!given, "{flag} applies to --motion flow only (the flows between the keys)");
                }
                let d = ManifoldMotion::default();
                let refine = match (self.refine, self.key_flow) {
                    (Some(false), Some(_)) => anyhow::bail!("--key-flow needs a flow to compute: --motion flow, or --refine true"),
                    (Some(false), None) => None,
                    (None, None) => d.refine,
                    (_, key_flow) => Some(key_flow.or(d.refine).unwrap_or_default()),
                };
                Motion::Manifold(ManifoldMotion { refine })
            }
        };
        Ok(WarpOptions { motion, sampling: self.sampling, keep_texture: self.keep_texture, ..WarpOptions::default() })
    }

    /// The manifold-path settings the flags give.
    fn manifold(&self) -> ManifoldOptions {
        ManifoldOptions { neighbours: self.neighbours, smooth: self.smooth, cost: self.hop_cost, pace: self.pace }
    }
}

pub fn run(args: &InterpolateArgs) -> anyhow::Result<()> {
    let warp = args.warp()?;
    let (spec, trim) = key_spec(args)?;
    // `--size model` is every method's size; any other size is checked before anything is read.
    if args.size.is_some_and(|s| s != full_size::OutputSize::Model) {
        full_size::check(args.method, args.structure, &warp)?;
    }
    anyhow::ensure!(args.smooth >= 0.0 && args.smooth.is_finite(), "--smooth must be 0 or more");
    anyhow::ensure!(args.neighbours >= 1, "--neighbours must be at least 1");
    anyhow::ensure!((0.0..=1.0).contains(&args.directness), "--directness must be between 0 and 1");
    anyhow::ensure!(args.lambda >= 0.0, "--lambda must be 0 or more");
    path::check_times(&spec.iter().map(|k| k.time).collect::<Vec<_>>())?;
    let backend = match args.gpu {
        GpuChoice::Off => Backend::Cpu,
        GpuChoice::Auto => Backend::auto(),
        GpuChoice::On => Backend::Gpu(Box::new(GpuContext::headless().context("--gpu on")?)),
    };
    let total = spec.last().map_or(0, |k| k.time - spec[0].time + 1) as usize;
    let mut out = full_size::Output::new(&args.out, &args.prefix, total, trim);
    let drawn = match &args.model {
        Some(model) => with_model(args, model, &spec, warp, &backend, &mut out),
        None => untrained(args, &spec, warp, &backend, &mut out),
    };
    let count = match drawn {
        Ok(Drawn::Frames(mut frames, size)) => {
            if trim {
                frames.pop();
                frames.remove(0);
            }
            let names = SequenceNames::numbered(&args.prefix, frames.len());
            let written = pixels::write_sequence_sized(&args.out, &names, &frames, size, &mut |_| true)
                .with_context(|| format!("writing frames to {}", args.out.display()))?;
            written.len()
        }
        Ok(Drawn::Written) => out.publish()?,
        // `out` is dropped unpublished: what it staged goes, and an earlier run's frames stay.
        Err(e) => return Err(e),
    };
    println!("wrote {count} frames to {}", args.out.display());
    Ok(())
}

/// Every frame from the first key's time to the last (planar f32) and their `(height, width)`,
/// drawn with the model at `model_path`.
fn with_model(
    args: &InterpolateArgs,
    model_path: &Path,
    spec: &[KeyAt],
    warp: WarpOptions,
    backend: &Backend,
    out: &mut full_size::Output,
) -> anyhow::Result<Drawn> {
    let (model, _) = Model::load(model_path).with_context(|| format!("loading {}", model_path.display()))?;
    let wanted: Vec<Keyframe> = spec.iter().map(|k| k.key.clone()).collect();
    warn_if_truncated(args, model_path, &model, &wanted);
    let resolved = keys::resolve(&model, &wanted, || keys::source_path(model_path, &model.meta, args.video.as_deref()))
        .context("resolving keyframes")?;
    let timed: Vec<TimedKey> = resolved
        .into_iter()
        .zip(spec)
        .map(|(key, at)| TimedKey { key, time: at.time, training_index: path::training_index(&model, &at.key) })
        .collect();
    let segments = segments(args, &model, spec)?;
    let opts = args.manifold();
    let graph = path::needs_graph(&timed, &segments).then(|| path::model_graph(&model, opts.neighbours));
    let plans = path::plan(&timed, &segments, graph.as_ref(), &opts).context("planning the paths")?;
    // Detail transfer reads the nearest training frames, and a footage path shows the frames
    // it passes: decode the whole training clip.
    let clip = match args.method == Method::Detail || plans.iter().any(|p| p.kind == PathKind::Footage) {
        true => Some(keys::training_clip(model_path, &model, args.video.as_deref()).context("reading the training frames")?),
        false => None,
    };
    describe(&plans);
    // At the footage's size the source is read; by default, a source that is not found leaves
    // the model's size.
    let video = match (args.size, keys::source_path(model_path, &model.meta, args.video.as_deref())) {
        (_, Ok(video)) => Some(video),
        (Some(_), Err(e)) => return Err(e.into()),
        (None, Err(e)) => {
            eprintln!("note: drawn at the model's size ({}²), not the footage's: {e}", model.meta.res());
            None
        }
    };
    let how = path::Render { method: args.method, detail: args.detail(), clip: clip.as_ref(), backend: Some(backend), warp };
    if let Some(video) = video {
        let (crop, res) = (&model.meta.preprocess.crop, model.meta.res());
        let meta = &model.meta;
        let shown = |n: u32| chad::video::shown(&meta.held_to_kept, &meta.numbers, n);
        let frame = (meta.source.width, meta.source.height);
        let source = full_size::Source { video: &video, frame, crop, shown: &shown, footage: clip.as_ref() };
        let job = full_size::Job { source, model: Some(&model), spec, timed: &timed, plans: &plans, res, how: &how };
        if let Some(size) = full_size::size_for(args.size, &job) {
            return full_size::draw(&job, size, out);
        }
    }
    let frames = path::render(Some(&model), model.meta.res(), &timed, &plans, &how).context("interpolating")?;
    Ok(Drawn::Frames(frames, (model.meta.res(), model.meta.res())))
}

/// Each segment's path and easing, and the via frames its first key's line or `--via` gave,
/// as training frames of `model`.
fn segments(args: &InterpolateArgs, model: &Model, spec: &[KeyAt]) -> anyhow::Result<Vec<Segment>> {
    let (first, last) = model.meta.source_range();
    spec[..spec.len() - 1]
        .iter()
        .enumerate()
        .map(|(i, at)| {
            let via = Via::new(&at.via).map_err(|e| anyhow::anyhow!("segment {}: {e}", i + 1))?;
            let via = via.map(|n| model.meta.kept_for_number(n).map(|j| j as u32)).map_err(|n| {
                let label = chad::video::number_label;
                anyhow::anyhow!(
                    "segment {}: via frame {} is out of range: the model knows frames {}..={}",
                    i + 1,
                    label(n),
                    label(first),
                    label(last)
                )
            })?;
            Ok(Segment::new(args.path, args.ease).via(via).direct(args.directness))
        })
        .collect()
}

/// Says which path each segment took and why.
fn describe(plans: &[path::SegmentPlan]) {
    for (i, plan) in plans.iter().enumerate() {
        let through = match plan.nodes.len() {
            0 => String::new(),
            n => format!(" through {n} training frames"),
        };
        println!("segment {}: {} path{through} ({})", i + 1, plan.kind, plan.reason.describe());
    }
}

/// Says so when the training clip the keys are read from was cut short (a key past the cut is
/// then refused by `keys::resolve`, with the same counts).
fn warn_if_truncated(args: &InterpolateArgs, model_path: &Path, model: &Model, wanted: &[Keyframe]) {
    let from_clip = args.method == Method::Detail || wanted.iter().any(|k| !matches!(k, Keyframe::Image(_)));
    let Some(path) = from_clip.then(|| keys::source_path(model_path, &model.meta, args.video.as_deref()).ok()).flatten() else {
        return;
    };
    // An unreadable source is reported where it is read.
    if let Some(t) = chad::video::survey_source(&path).ok().and_then(|info| info.truncation) {
        warn_truncated(&path, &t);
    }
}

/// The keys with times, and whether to leave the two keys out of the output (the
/// `--from/--to` form without `--include-keys`).
fn key_spec(args: &InterpolateArgs) -> anyhow::Result<(Vec<KeyAt>, bool)> {
    let (mut keys, trim) = listed_keys(args)?;
    path::add_via(&mut keys, &args.via)?;
    Ok((keys, trim))
}

/// The keys as --keys, --keys-file or --from/--to give them.
fn listed_keys(args: &InterpolateArgs) -> anyhow::Result<(Vec<KeyAt>, bool)> {
    if let Some(keys) = &args.keys {
        return Ok((keys.clone(), false));
    }
    if let Some(file) = &args.keys_file {
        let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
        let keys = path::parse_keys_file(&text).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
        return Ok((keys, false));
    }
    match (&args.from, &args.to, args.frames) {
        (Some(from), Some(to), Some(n)) => {
            anyhow::ensure!(n >= 1 || args.include_keys, "--frames must be at least 1");
            let n = u32::try_from(n).context("--frames is too large")?;
            Ok((vec![KeyAt::new(from.clone(), 0), KeyAt::new(to.clone(), n + 1)], !args.include_keys))
        }
        _ => anyhow::bail!("give the keyframes: --from A --to B --frames N, --keys KEY@TIME,… or --keys-file FILE"),
    }
}

/// `--gpu`: where per-pixel work runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GpuChoice {
    Auto,
    On,
    Off,
}

#[cfg(test)]
mod tests;
