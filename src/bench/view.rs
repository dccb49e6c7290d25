//! `chad bench view`: the time from a key edit to the in-betweens on screen, as the editor
//! sees it. The editor's worker opens the model and its clip; for each edit the segment's
//! second key moves to another source frame and the render request goes out with the viewer's
//! size, and the bench times the model's-size frames (what the viewer shows first) and the
//! viewer's-size frames (drawn again from the source at that size). Rows: keys near each other
//! (the straight line) and far apart (the footage path).

use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Args;

use super::report::Report;
use super::stats::{mean_se, percentile};
use super::ModelArgs;
use chad::project::{segment_specs, Command, Project};
use chad::worker::{Cancel, Event, Job, Worker};

#[derive(Debug, Args)]
pub struct BenchViewArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// The viewer's size on screen, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x480")]
    pub view: String,
    /// Key edits per row.
    #[arg(long, default_value_t = 8)]
    pub edits: usize,
    /// In-betweens of the segment.
    #[arg(long, default_value_t = 8)]
    pub frames: u32,
    /// One JSON object per figure on standard output.
    #[arg(long)]
    pub json: bool,
}

/// The seconds from a render request to the segment at the model's size and at the viewer's.
fn one_edit(w: &Worker, doc: &Project, view: (u32, u32)) -> anyhow::Result<(f64, f64)> {
    let t0 = Instant::now();
    w.send(Job::Render { specs: segment_specs(doc), synthesis: doc.synthesis, focus: 1, poses: Vec::new(), view: Some(view) });
    let mut at_model = None;
    loop {
        let left = Duration::from_secs(300).checked_sub(t0.elapsed()).ok_or_else(|| anyhow::anyhow!("no frames within 300 s"))?;
        match w.events.recv_timeout(left)? {
            Event::Segment { frames, .. } => {
                let size = frames.first().map(|f| (f.width as u32, f.height as u32));
                let t = t0.elapsed().as_secs_f64();
                if size == Some(view) {
                    return Ok((at_model.unwrap_or(t), t));
                }
                at_model.get_or_insert(t);
            }
            Event::RenderFailed { error, .. } => anyhow::bail!("the segment failed: {error}"),
            Event::ViewRefused { why, .. } => anyhow::bail!("not drawn at the viewer's size: {why}"),
            _ => {}
        }
    }
}

pub fn run(args: &BenchViewArgs) -> anyhow::Result<()> {
    let report = Report::new("bench-view", args.json);
    let (w, h) = args.view.split_once('x').ok_or_else(|| anyhow::anyhow!("--view: expected WIDTHxHEIGHT"))?;
    let view: (u32, u32) = (w.parse()?, h.parse()?);
    let (model, _) = chad::model::Model::load(&args.model.model)?;
    let source = chad::keys::source_path(&args.model.model, &model.meta, args.model.video.as_deref())?;
    let worker = Worker::spawn(None, false, Arc::new(|| {}))?;
    worker.send(Job::Open { model: args.model.model.clone(), source: source.clone(), cancel: Cancel::default() });
    loop {
        match worker.events.recv_timeout(Duration::from_secs(600))? {
            Event::Opened { .. } => break,
            Event::OpenFailed(e) => anyhow::bail!("opening the model: {e}"),
            _ => {}
        }
    }
    let numbers = &model.meta.numbers;
    anyhow::ensure!(numbers.len() > 2 * args.edits + 2, "the clip has too few frames for {} edits", args.edits);
    report.say(format!("bench view: {view:?} viewer, {} in-betweens, {} edits a row, CPU", args.frames, args.edits));
    let last = numbers.len() - 1;
    // Near: the second key a few kept frames on; far: half the clip away.
    for (row, step) in [("near keys", 2usize), ("far keys", last / 2)] {
        let (mut to_model, mut to_view) = (Vec::new(), Vec::new());
        for e in 0..args.edits {
            let a = (e * last / (args.edits + 1)).min(last);
            let b = (a + step) % (last + 1);
            let mut doc = Project::new(source.clone(), args.model.model.clone(), model.meta.preprocess.clone(), 12.0);
            for (time, i) in [(0, a), (args.frames + 1, b)] {
                chad::project::apply(&mut doc, &Command::AddKey { time, source_frame: numbers[i] }, &Default::default())?;
            }
            let (tm, tv) = one_edit(&worker, &doc, view)?;
            to_model.push(tm * 1e3);
            to_view.push(tv * 1e3);
        }
        for (figure, v) in [("to the model's size", &to_model), ("to the viewer's size", &to_view)] {
            let (m, se) = mean_se(v);
            report.say(format!("{row}: {figure}: {m:.0} ± {se:.0} ms (median {:.0}, worst {:.0})", percentile(v, 0.5), percentile(v, 1.0)));
            report.figure(figure, m, "ms", serde_json::json!({ "row": row, "view": args.view, "frames": args.frames }));
        }
    }
    Ok(())
}
