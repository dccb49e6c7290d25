//! `chad interpolate` without a model: the in-betweens drawn from the video alone, by the
//! methods that need none.

use std::path::Path;

use anyhow::Context;

use chad::gpu::Backend;
use chad::inbetween::warp::{MotionKind, WarpOptions};
use chad::inbetween::Method;
use chad::keys::{self, Keyframe};
use chad::path::{self, KeyAt, Segment, TimedKey};
use chad::video::{self, Preprocess};

use super::{describe, full_size, Drawn, InterpolateArgs};

/// [`with_model`] without a model: `--video` decoded by `--crop` and `--res` up to a little past
/// the last key, and the in-betweens drawn by the methods that need no model. What needs one is
/// refused by name, with how to get one.
pub fn untrained(
    args: &InterpolateArgs,
    spec: &[KeyAt],
    warp: WarpOptions,
    backend: &Backend,
    out: &mut full_size::Output,
) -> anyhow::Result<Drawn> {
    let video = args.video.as_deref().context("give the model (--model M), or a video to draw from without one (--video V)")?;
    let train = format!("train one with `chad train --video {} --out M` and pass --model M", video.display());
    if args.method.needs_model() {
        anyhow::bail!("--method {} needs a trained model: {train}; without one, use --method warp, flow or crossfade", args.method.name());
    }
    if args.method == Method::Warp && warp.motion.kind() == MotionKind::Manifold {
        anyhow::bail!("--motion manifold: the manifold's own motion needs a trained model: {train}; without one, use --motion flow");
    }
    if spec.iter().any(|k| matches!(k.key, Keyframe::Pose(_))) {
        anyhow::bail!("a pose key is solved for on the manifold, which needs a trained model: {train}");
    }
    let last = spec.iter().filter_map(|k| if let Keyframe::Frame(n) = k.key { Some(n) } else { None }).max().unwrap_or(0);
    let crop = crate::cli::train::parse_crop(args.crop.as_deref().unwrap_or("full"), video)?;
    // A video is decoded only a little past the last key (a folder, numbered as its files
    // say, whole).
    let info = video::survey_source(video).with_context(|| format!("reading {}", video.display()))?;
    let range = match (info.kind, info.frame_count) {
        (video::SourceKind::Folder, _) | (_, None | Some(0)) => None,
        (_, Some(n)) => Some((0, last.saturating_add(keys::FOOTAGE_MARGIN).min(n as u32 - 1))),
    };
    let pre = Preprocess { crop, res: args.res.unwrap_or(Preprocess::default().res), range, stride: 1 };
    let clip = video::load_clip_with(video, &pre, true, video::OnTruncated::UseReadable, &mut |_, _| true)
        .with_context(|| format!("reading {}", video.display()))?;
    if let Some(t) = clip.source.truncation {
        warn_truncated(video, &t);
    }
    let wanted: Vec<Keyframe> = spec.iter().map(|k| k.key.clone()).collect();
    let resolved = keys::resolve_in_clip(&clip, &wanted).context("resolving keyframes")?;
    let timed: Vec<TimedKey> =
        resolved.into_iter().zip(spec).map(|(key, at)| TimedKey { key, time: at.time, training_index: None }).collect();
    anyhow::ensure!(
        spec.iter().all(|k| k.via.is_empty()),
        "via frames are passed through the footage the model was trained on: give --model, or leave out --via and the via column"
    );
    let segments = vec![Segment::new(args.path, args.ease); timed.len() - 1];
    let plans = match path::plan(&timed, &segments, None, &args.manifold()) {
        Err(e @ path::PathError::Untrained { .. }) => anyhow::bail!("{e}: {train}, or draw it on the straight line with --path linear"),
        plans => plans.context("planning the paths")?,
    };
    let res = clip.res as usize;
    describe(&plans);
    let shown = |n: u32| clip.shown(n);
    let frame = (clip.source.width, clip.source.height);
    let source = full_size::Source { video, frame, crop: &pre.crop, shown: &shown, footage: None };
    let how = path::Render { method: args.method, detail: args.detail(), clip: None, backend: Some(backend), warp };
    let job = full_size::Job { source, model: None, spec, timed: &timed, plans: &plans, res, how: &how };
    if let Some(size) = full_size::size_for(args.size, &job) {
        return full_size::draw(&job, size, out);
    }
    let frames = path::render(None, res, &timed, &plans, &how).context("interpolating")?;
    println!("drawn without a model from {} ({res}², {} crop)", video.display(), args.crop.as_deref().unwrap_or("full"));
    Ok(Drawn::Frames(frames, (res, res)))
}

/// The warning for a source cut short: both counts, and which frames can be keys.
pub fn warn_truncated(path: &Path, t: &video::Truncation) {
    let usable = if t.readable > 0 { format!("only frames 0..={} can be keys", t.readable - 1) } else { "no frame can be a key".into() };
    eprintln!("warning: {}: {t}; the file is damaged (cut short): {usable}", path.display());
}
