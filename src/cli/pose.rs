//! `chad pose`: a keyframe by dragging points of a reference key. Solves for the code whose
//! field moves each `--drag` point to its target (and holds each `--pin`), writes the posed
//! frame, prints each handle's remaining error in pixels, and with `--save` writes the pose
//! as a file that `chad interpolate --keys pose.json@12` accepts as a key.

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::keys::{self, Keyframe};
use chad::model::Model;
use chad::pose::{Handle, PoseFile, Poser, SolveParams};

#[derive(Debug, Args)]
pub struct PoseArgs {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// The reference key: a source frame number or an image file.
    #[arg(long)]
    pub from: Keyframe,
    /// A handle: the point X,Y of the reference frame moves to X2,Y2 (pixels of the model's
    /// frames, x right, y down). Repeat for more handles.
    #[arg(long = "drag", value_name = "X,Y:X2,Y2")]
    pub drags: Vec<Drag>,
    /// A point that holds still. Repeat for more.
    #[arg(long = "pin", value_name = "X,Y")]
    pub pins: Vec<Point>,
    /// Where to write the posed frame (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the pose (reference key and handles) as a JSON file usable as a key.
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Weight of the prior that keeps the pose near the clip's frames (0: handles only).
    #[arg(long, default_value_t = SolveParams::default().prior_weight)]
    pub prior: f32,
}

/// A point `X,Y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point(pub [f32; 2]);

impl FromStr for Point {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (x, y) = s.split_once(',').ok_or_else(|| format!("`{s}` is not a point X,Y"))?;
        let num = |v: &str| v.trim().parse::<f32>().map_err(|_| format!("`{v}` in `{s}` is not a number"));
        Ok(Self([num(x)?, num(y)?]))
    }
}

/// A drag `X,Y:X2,Y2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drag(pub Handle);

impl FromStr for Drag {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (a, b) = s.split_once(':').ok_or_else(|| format!("`{s}` is not a drag X,Y:X2,Y2"))?;
        Ok(Self(Handle::drag(a.parse::<Point>()?.0, b.parse::<Point>()?.0)))
    }
}

pub fn run(args: &PoseArgs) -> anyhow::Result<()> {
    anyhow::ensure!(!args.drags.is_empty(), "give at least one --drag X,Y:X2,Y2 (a pose with pins only is the reference itself)");
    anyhow::ensure!(args.prior >= 0.0 && args.prior.is_finite(), "--prior must be 0 or more");
    anyhow::ensure!(!matches!(args.from, Keyframe::Pose(_)), "--from must be a source frame or an image, not another pose");
    let handles: Vec<Handle> = args.drags.iter().map(|d| d.0).chain(args.pins.iter().map(|p| Handle::pin(p.0))).collect();
    let (model, _) = Model::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    chad::pose::solve::check_handles(&handles, model.meta.res())?;
    let reference =
        keys::resolve(&model, std::slice::from_ref(&args.from), || keys::source_path(&args.model, &model.meta, args.video.as_deref()))
            .context("resolving the reference key")?
            .remove(0);
    let poser = Poser::new(&model)?;
    let started = Instant::now();
    let params = SolveParams { prior_weight: args.prior, ..SolveParams::default() };
    let (key, solution) = keys::posed(&poser, &reference, &handles, &params)?;
    let secs = started.elapsed().as_secs_f64();
    let res = model.meta.res();
    let png = chad::pixels::encode_png(&key.pixels, res as u32, res as u32, image::ExtendedColorType::Rgb8)
        .context("encoding the posed frame")?;
    chad::fs::write_atomic(&args.out, &png).with_context(|| format!("writing {}", args.out.display()))?;
    for (i, h) in handles.iter().enumerate() {
        let what = if h.pinned {
            format!("pin ({:.1}, {:.1})", h.from[0], h.from[1])
        } else {
            format!("drag ({:.1}, {:.1}) → ({:.1}, {:.1})", h.from[0], h.from[1], h.to[0], h.to[1])
        };
        println!("handle {i}: {what}: {:.2} px off (was {:.2})", solution.after[i], solution.before[i]);
    }
    println!(
        "mean handle error {:.2} px (was {:.2}); {} steps ({} exact Jacobians) in {:.0} ms; distance to the clip's codes {:.2} (soft minimum, × typical neighbour distance²); wrote {}",
        solution.mean_after(),
        solution.mean_before(),
        solution.steps,
        solution.jacobians,
        secs * 1e3,
        solution.prior,
        args.out.display()
    );
    if let Some(path) = &args.save {
        let from = match &args.from {
            Keyframe::Frame(n) => n.to_string(),
            Keyframe::Image(p) => std::path::absolute(p).unwrap_or_else(|_| p.clone()).display().to_string(),
            Keyframe::Pose(p) => anyhow::bail!("{}: a pose cannot stand on another pose", p.display()),
        };
        PoseFile::new(from, handles).save(path)?;
        println!("saved the pose to {} (use it as a key: --keys {}@TIME)", path.display(), path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drags_and_points_parse_and_bad_ones_say_why() {
        assert_eq!("1,2.5:3,-4".parse::<Drag>(), Ok(Drag(Handle::drag([1.0, 2.5], [3.0, -4.0]))));
        assert_eq!(" 7 , 8".parse::<Point>(), Ok(Point([7.0, 8.0])));
        assert!("1,2".parse::<Drag>().unwrap_err().contains("X,Y:X2,Y2"));
        assert!("1;2".parse::<Point>().unwrap_err().contains("X,Y"));
        assert!("1,a:3,4".parse::<Drag>().unwrap_err().contains("`a`"));
    }
}
