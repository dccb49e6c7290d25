//! `chad info`: a summary of a clip or a model file.

use std::path::Path;

use anyhow::Context;

use chad::model::file::GanDesign;
use chad::model::Model;
use chad::video;

pub fn run(path: &Path) -> anyhow::Result<()> {
    if path.is_file() && looks_like_model(path) {
        model_info(path)
    } else {
        clip_info(path)
    }
}

/// `chad info MODEL`: what the model was trained on, its networks and its training.
fn model_info(path: &Path) -> anyhow::Result<()> {
    let (model, extra) = Model::load(path).with_context(|| format!("loading {}", path.display()))?;
    let m = &model.meta;
    println!("CHAD model {} (format version {})", path.display(), m.version);
    println!(
        "  resolution  {}² ({:?}, range {:?}, stride {})",
        m.preprocess.res, m.preprocess.crop, m.preprocess.range, m.preprocess.stride
    );
    println!(
        "  source      {} ({:?}, {}×{}, {} frames read, fps {:?})",
        m.source.path, m.source.kind, m.source.width, m.source.height, m.source.frames_read, m.source.fps
    );
    println!(
        "  frames      {} distinct training frames (source frames {}..={}), {} segment(s)",
        m.numbers.len(),
        m.numbers.first().unwrap_or(&0),
        m.numbers.last().unwrap_or(&0),
        m.segments.last().map_or(0, |s| s + 1)
    );
    if let Some(line) = model_takes_line(path, &model) {
        println!("{line}");
    }
    println!("  encoder     PCA, |Z| = {}, top variance {:.4}", model.k(), model.pca.variances.first().unwrap_or(&0.0));
    let reads = match m.decoder.inputs {
        Some(n) if n < m.decoder.z_dim => format!(", reads the first {n} of the {} code components", m.decoder.z_dim),
        _ => String::new(),
    };
    println!("  decoder     field {}² → {}², channels {:?}{reads}", m.decoder.field_res, m.decoder.res, m.decoder.channels);
    if !m.holdout.is_empty() {
        println!("  held out    every {:?}-th frame, gaps {:?}", m.holdout.every, m.holdout.gaps);
    }
    let t = &m.training;
    println!(
        "  training    {} / {} steps, {:.0} s, seed {}, last loss {}",
        t["step"],
        t["total_steps"],
        t["wall_secs"].as_f64().unwrap_or(0.0),
        t["config"]["seed"],
        t["losses"].as_array().and_then(|l| l.last()).map_or("-".into(), ToString::to_string)
    );
    println!("  validation  {}", super::train::validation_summary(t));
    match m.gan.as_ref().map(|g| (&g.config, g)) {
        Some((GanDesign::Anchors(c), g)) => println!(
            "  generator   γ by deformation: {} nearest training frames moved onto the field, spread {}, {}; fitted in {:.0} s (L1 {:.4})",
            c.neighbours,
            c.spread,
            if c.radius == 0 { "one weight each".to_string() } else { format!("weighed per pixel over {} px", c.radius) },
            g.training["wall_secs"].as_f64().unwrap_or(0.0),
            g.training["l1"].as_f64().unwrap_or(f64::NAN)
        ),
        Some((GanDesign::Earlier(_), _)) => println!("  generator   {}", chad::model::file::EARLIER_GAN),
        None => println!("  generator   none (only --method warp and crossfade)"),
    }
    if !extra.is_empty() {
        println!("  (a checkpoint: resume with `chad train --resume`)");
    }
    let protection = chad::model::protection(path).with_context(|| format!("reading {}", path.display()))?;
    println!("  integrity   {}", protection.advice(path));
    Ok(())
}

/// `chad info CLIP`: the clip's size, orientation, frames, rate, takes and numbering gaps.
fn clip_info(path: &Path) -> anyhow::Result<()> {
    let i = video::survey_source(path).with_context(|| format!("opening {}", path.display()))?;
    println!("clip {} ({:?})", i.path.display(), i.kind);
    println!("  size        {}×{}", i.width, i.height);
    if !i.orientation.is_upright() {
        let (w, h) = i.orientation.shown_size((i.width, i.height));
        println!("  rotation    {} (stored {w}×{h}; shown, trained and exported upright)", i.orientation);
    }
    println!("  frames      {}", i.frame_count.map_or("unknown".into(), |n| n.to_string()));
    match i.variable_rate {
        Some(mean) => println!(
            "  fps         variable: {mean:.3} on average; laid at its regular {} fps, each frame the picture shown then",
            i.fps.map_or("unknown".into(), |f| format!("{f:.3}"))
        ),
        None => println!("  fps         {}", i.fps.map_or("unknown".into(), |f| format!("{f:.3}"))),
    }
    if let Some(t) = i.truncation {
        println!("  {t}");
        println!(
            "              the file was cut short: copy it again from its source (or train on the readable part with --allow-truncated)"
        );
    }
    for (t, take) in i.takes.iter().enumerate() {
        let frames = take.frames.map_or("frames unknown".into(), |n| format!("{n} frames"));
        println!("  take {:<6} {} ({frames}; keys {}:N)", t + 1, take.path.display(), t + 1);
    }
    if let Some(gaps) = gaps_line(&i.gaps) {
        println!("  {gaps}");
    }
    Ok(())
}

/// A model of several takes: each take's training frames and where it is.
fn model_takes_line(path: &Path, model: &Model) -> Option<String> {
    let stored = Path::new(&model.meta.source.path);
    if !stored.extension().is_some_and(|e| e.eq_ignore_ascii_case(video::TAKES_EXT)) {
        return None;
    }
    let list = chad::keys::source_path(path, &model.meta, None).ok()?;
    let takes = video::read_takes(&list).ok()?;
    let lines: Vec<String> = takes
        .iter()
        .enumerate()
        .map(|(t, take)| {
            let n = model.meta.numbers.iter().filter(|&&n| video::split_number(n).0 as usize == t + 1).count();
            format!("  take {:<6} {} ({n} training frames; keys {}:N)", t + 1, take.display(), t + 1)
        })
        .collect();
    Some(lines.join("\n"))
}

/// Where a folder's numbering jumps, the first few of them.
fn gaps_line(gaps: &[video::NumberGap]) -> Option<String> {
    const SHOWN: usize = 8;
    if gaps.is_empty() {
        return None;
    }
    let listed: Vec<String> = gaps.iter().take(SHOWN).map(ToString::to_string).collect();
    let more = if gaps.len() > SHOWN { format!(", and {} more", gaps.len() - SHOWN) } else { String::new() };
    Some(format!("numbering gaps: {}{more} (each starts a new segment: training windows do not cross it)", listed.join(", ")))
}

/// A safetensors file starts with an 8-byte header length followed by `{`.
fn looks_like_model(path: &Path) -> bool {
    let mut head = [0u8; 9];
    std::fs::File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head)).is_ok() && head[8] == b'{'
}
