//! `chad bench pose`: the figures of the pose solver. For random pairs of training frames
//! (a, b) far apart, the handles are the points of largest motion between them by the
//! project's DIS flow (forward–backward consistent, spread apart): each drags a's point to its
//! position in b. Reports, per prior weight, the mean handle error before and after the solve,
//! the PSNR of the posed frame against the true frame b beside that of a against b (paired:
//! mean ± s.e. of the difference, wins), the manifold's own ceiling (a warped by b's code), the
//! posed frame's sharpness relative to b's, the time per solve and the time to draw the posed
//! frame from the solved code.

use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::image_buf::PlanarRef;
use chad::keys::{self, Key};
use chad::model::Model;
use chad::pixels::{planar, planar_image};
use chad::pose::{self, Handle, Poser, SolveParams};
use chad::rng::SplitMix64;
use chad::synth::flow::{consistent, dis_flow_pair, FlowParams};
use chad::synth::metrics;
use chad::video::Clip;

use super::report::Report;

#[derive(Debug, Args)]
pub struct BenchPoseArgs {
    #[command(flatten)]
    pub clip: super::ModelArgs,
    /// Number of random frame pairs.
    #[arg(long, default_value_t = 20)]
    pub pairs: usize,
    /// Least distance between the two frames, in source frames.
    #[arg(long, default_value_t = 30)]
    pub min_gap: u32,
    /// Handles per pair (the points of largest motion).
    #[arg(long, default_value_t = 8)]
    pub handles: usize,
    /// Prior weights to compare (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0,0.3,1")]
    pub priors: Vec<f32>,
    /// Random seed for the pairs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// One JSON object per figure on standard output (the prose goes to standard error).
    #[arg(long)]
    pub json: bool,
    /// With a model that has γ: write `pose_gamma.png` here, for the first four pairs of the
    /// first prior, the true frame b, the posed frame, γ's frame and γ with the posed detail.
    #[arg(long)]
    pub strip: Option<std::path::PathBuf>,
}

/// One pair's handles and the frames it is measured on.
struct Case {
    a: usize,
    b: usize,
    handles: Vec<Handle>,
}

pub fn run(args: &BenchPoseArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.pairs >= 1, "--pairs must be at least 1");
    anyhow::ensure!((1..=pose::MAX_HANDLES).contains(&args.handles), "--handles must be 1..={}", pose::MAX_HANDLES);
    anyhow::ensure!(args.priors.iter().all(|w| *w >= 0.0 && w.is_finite()), "--priors must be 0 or more");
    let out = Report::new("bench-pose", args.json);
    let (model, _) = Model::load(&args.clip.model).with_context(|| format!("loading {}", args.clip.model.display()))?;
    let clip = keys::training_clip(&args.clip.model, &model, args.clip.video.as_deref()).context("reading the training frames")?;
    let res = model.meta.res();
    let train: Vec<usize> = (0..clip.len()).filter(|&i| !model.meta.is_held_out(i)).collect();
    anyhow::ensure!(train.len() >= 2, "the model has fewer than two training frames");
    let cases = draw_cases(args, &clip, &train, res)?;
    out.say(format!(
        "{}: {} pairs of training frames ≥ {} source frames apart, {} handles each (largest consistent DIS motion), {res}², seed {}",
        args.clip.model.display(),
        args.pairs,
        args.min_gap,
        args.handles,
        args.seed
    ));
    let poser = Poser::new(&model)?;
    let frame = |i: usize| planar(clip.frame(i), res);
    let f32s = |v: &[u8]| planar(v, res);
    // What does not depend on the prior: a against b, and a warped by b's own code.
    let base: Vec<(f64, f64, f64)> = cases
        .iter()
        .map(|c| {
            let ceiling = pose::posed_frame(&model, clip.frame(c.a), model.code(c.a), model.code(c.b))?;
            let tb = frame(c.b);
            Ok((metrics::psnr(&frame(c.a), &tb), metrics::psnr(&f32s(&ceiling), &tb), metrics::sharpness(&tb, 3, res, res)))
        })
        .collect::<anyhow::Result<_>>()?;
    let a_psnr: Vec<f64> = base.iter().map(|b| b.0).collect();
    out.say(format!(
        "frame a against b: {:.2} dB; a warped by b's own code (the manifold's ceiling): {:.2} dB\n",
        mean(&a_psnr),
        mean(&base.iter().map(|b| b.1).collect::<Vec<_>>())
    ));
    out.say("prior   handle error before → after (px)   posed vs b (dB)   − (a vs b): mean ± s.e.  wins   sharpness   time/solve   failed   work, posed frame");
    let bench = Bench {
        model: &model,
        clip: &clip,
        poser: &poser,
        cases: &cases,
        base: &base,
        a_psnr: &a_psnr,
        res,
        handles: args.handles,
        strip: std::cell::RefCell::new(args.strip.clone().map(|dir| (dir, Vec::new()))),
    };
    for &w in &args.priors {
        bench.prior_row(&out, w)?;
    }
    Ok(())
}

/// `args.pairs` pairs of training frames at least `args.min_gap` source frames apart, each with
/// handles along its largest consistent motion.
fn draw_cases(args: &BenchPoseArgs, clip: &Clip, train: &[usize], res: usize) -> anyhow::Result<Vec<Case>> {
    let mut rng = SplitMix64::new(args.seed);
    let mut cases = Vec::new();
    let mut tries = 0;
    while cases.len() < args.pairs {
        tries += 1;
        anyhow::ensure!(tries < 100_000, "no {} pairs of training frames are {} source frames apart", args.pairs, args.min_gap);
        let (a, b) = (train[rng.below(train.len())], train[rng.below(train.len())]);
        if clip.numbers[a].abs_diff(clip.numbers[b]) < args.min_gap {
            continue;
        }
        let handles = largest_motion(planar_image(clip.frame(a), res).view(), planar_image(clip.frame(b), res).view(), args.handles);
        if !handles.is_empty() {
            cases.push(Case { a, b, handles });
        }
    }
    Ok(cases)
}

/// What every prior's row of the bench shares: the model, its clip and poser, the cases and
/// what does not depend on the prior (PSNR of a against b, the ceiling, b's sharpness).
struct Bench<'a> {
    model: &'a Model,
    clip: &'a Clip,
    poser: &'a Poser<'a>,
    cases: &'a [Case],
    base: &'a [(f64, f64, f64)],
    a_psnr: &'a [f64],
    res: usize,
    handles: usize,
    /// Where the strip goes, and its rows so far.
    strip: std::cell::RefCell<Option<(std::path::PathBuf, Vec<Vec<f32>>)>>,
}

impl Bench<'_> {
    /// Solves every case with prior weight `w` and reports the row and its figures.
    fn prior_row(&self, out: &Report, w: f32) -> anyhow::Result<()> {
        let res = self.res;
        let params = SolveParams { prior_weight: w, ..SolveParams::default() };
        let (mut before, mut after, mut psnr, mut diff, mut sharp, mut secs, mut failed) = (vec![], vec![], vec![], vec![], vec![], 0.0, 0);
        let mut work = (0.0, 0.0);
        let mut render = 0.0;
        // γ's frame of the solved code, and γ with the posed frame's detail (λ = 1), each paired
        // against the posed frame: PSNR against b, sharpness.
        let mut gamma: [(Vec<f64>, Vec<f64>); 2] = Default::default();
        for (c, base) in self.cases.iter().zip(self.base) {
            let reference = Key::from_clip(self.clip, c.a, self.model.code(c.a).to_vec());
            let t = Instant::now();
            let solved = self.poser.solve(&reference.code, &c.handles, &params);
            secs += t.elapsed().as_secs_f64();
            let solution = match solved {
                Ok(s) => s,
                Err(e) => {
                    failed += 1;
                    out.say(format!("  prior {w}, frames {} → {}: {e}", self.clip.numbers[c.a], self.clip.numbers[c.b]));
                    continue;
                }
            };
            work.0 += solution.steps as f64;
            work.1 += solution.jacobians as f64;
            let t = Instant::now();
            let pixels = pose::posed_frame(self.model, &reference.pixels, &reference.code, &solution.code)?;
            render += t.elapsed().as_secs_f64();
            let posed = planar(&pixels, res);
            let p = metrics::psnr(&posed, &planar(self.clip.frame(c.b), res));
            before.push(f64::from(solution.mean_before()));
            after.push(f64::from(solution.mean_after()));
            psnr.push(p);
            diff.push(p - base.0);
            sharp.push(metrics::sharpness(&posed, 3, res, res) / base.2);
            self.gamma_case(c, &solution.code, (&posed, p), base.2, &mut gamma)?;
        }
        let (m, se) = super::stats::mean_se(&diff);
        let wins = diff.iter().filter(|d| **d > 0.0).count();
        let ms = secs / self.cases.len() as f64 * 1e3;
        let render_ms = render / diff.len().max(1) as f64 * 1e3;
        let solved = diff.len().max(1) as f64;
        out.say(format!(
            "{w:<7} {:>14.2} → {:<5.2}               {:>8.2}          {m:>+6.2} ± {se:.2}  {wins:>3}/{}   {:>7.3}   {ms:>7.1} ms   {failed}   {:.1} steps, {:.1} Jacobians; frame {render_ms:.1} ms",
            mean(&before),
            mean(&after),
            mean(&psnr),
            diff.len(),
            mean(&sharp),
            work.0 / solved,
            work.1 / solved,
        ));
        for ((d, s), name) in gamma.iter().zip(["γ's frame", "γ + the posed frame's detail (λ 1)"]) {
            if d.is_empty() {
                continue;
            }
            let (m, se) = super::stats::mean_se(d);
            let wins = d.iter().filter(|v| **v > 0.0).count();
            out.say(format!("        {name} − posed frame: {m:+.2} ± {se:.2} dB, {wins}/{} won, sharpness {:.3}", d.len(), mean(s)));
            out.figure("gamma_minus_posed_db", m, "dB", serde_json::json!({ "prior": w, "what": name, "se": se, "wins": wins }));
        }
        let at = serde_json::json!({ "res": res, "prior": w, "pairs": self.cases.len(), "handles": self.handles });
        for (figure, value, unit) in [
            ("handle_error_before", mean(&before), "px"),
            ("handle_error_after", mean(&after), "px"),
            ("psnr_posed", mean(&psnr), "dB"),
            ("psnr_a", mean(self.a_psnr), "dB"),
            ("psnr_gain", m, "dB"),
            ("psnr_gain_se", se, "dB"),
            ("wins", wins as f64, "pairs"),
            ("sharpness", mean(&sharp), "ratio to b"),
            ("time_per_solve", ms, "ms"),
            ("time_per_frame", render_ms, "ms"),
            ("failed", f64::from(failed), "pairs"),
            ("steps", work.0 / solved, "forward passes"),
            ("jacobians", work.1 / solved, "exact Jacobians"),
        ] {
            out.figure(figure, value, unit, at.clone());
        }
        Ok(())
    }
}

impl Bench<'_> {
    /// Pairs γ's frames of the solved `code` (with a model that has γ) against the posed frame
    /// (`posed`, its PSNR against b): into `rows`, their PSNR difference and their sharpness over
    /// b's (`b_sharpness`); the first four cases go into the strip.
    fn gamma_case(
        &self,
        c: &Case,
        code: &[f32],
        (posed, p): (&[f32], f64),
        b_sharpness: f64,
        rows: &mut [(Vec<f64>, Vec<f64>); 2],
    ) -> anyhow::Result<()> {
        let Some(g) = self.gamma_frames(c, code, posed)? else { return Ok(()) };
        let res = self.res;
        let truth = planar(self.clip.frame(c.b), res);
        if let Some((dir, frames)) = self.strip.borrow_mut().as_mut().filter(|(_, f)| f.len() < 16) {
            frames.extend([truth.clone(), posed.to_vec(), g[0].clone(), g[1].clone()]);
            if frames.len() == 16 {
                let grid: Vec<Vec<&[f32]>> = frames.chunks(4).map(|r| r.iter().map(|f| &f[..]).collect()).collect();
                super::gamma::write_grid(&dir.join("pose_gamma.png"), &grid, res)?;
            }
        }
        for ((d, s), img) in rows.iter_mut().zip(g) {
            d.push(metrics::psnr(&img, &truth) - p);
            s.push(metrics::sharpness(&img, 3, res, res) / b_sharpness);
        }
        Ok(())
    }

    /// For a model with γ: γ's frame of the solved `code` drawn without the training frames
    /// near b (b is the answer), and that frame with the detail of `posed` (the reference
    /// warped to the pose) put in by the screened-Poisson blend at λ = 1.
    fn gamma_frames(&self, c: &Case, code: &[f32], posed: &[f32]) -> anyhow::Result<Option<[Vec<f32>; 2]>> {
        let Some(gan) = &self.model.gan else { return Ok(None) };
        let g = &gan.anchors;
        let near_b = chad::model::gan::anchors::near_in_time(self.model, c.b);
        let x: Vec<f32> = self.model.low_fields(code)?.flatten_all()?.to_vec1()?;
        let frame = g.draw_without(self.model, code, &x, near_b)?;
        let res = self.res;
        let detailed = chad::synth::blend::screened_poisson(posed, &frame, 3, res, res, 1.0);
        Ok(Some([frame, detailed.iter().map(|v| v.clamp(0.0, 1.0)).collect()]))
    }
}

/// The mean of `v` (0 when empty).
fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The `n` points of largest consistent motion from `a` to `b` (at least a tenth of the frame
/// apart, 4 px from the border), as handles from their place in `a` to their place in `b`.
fn largest_motion(a: PlanarRef<'_>, b: PlanarRef<'_>, n: usize) -> Vec<Handle> {
    let (params, res) = (FlowParams::default(), a.h());
    // b(p) ≈ a(p + F(p)): F, on b's pixels, points to where p's content was in a.
    let (f, g) = dis_flow_pair(b, a, &params);
    let ok = consistent(&f, &g, res, res);
    let hw = res * res;
    let margin = 4.0;
    let max = (res - 1) as f32 - margin;
    let mut order: Vec<(f32, [f32; 2], [f32; 2])> = (0..hw)
        .filter(|&p| ok[p])
        .map(|p| {
            let to = [(p % res) as f32, (p / res) as f32];
            let from = [to[0] + f[p], to[1] + f[hw + p]];
            (f[p].hypot(f[hw + p]), from, to)
        })
        .filter(|(_, from, to)| [from[0], from[1], to[0], to[1]].iter().all(|v| (margin..=max).contains(v)))
        .collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0));
    let spacing = res as f32 / 10.0;
    let mut picked: Vec<Handle> = Vec::new();
    for (len, from, to) in order {
        if picked.len() == n || len < 0.5 {
            break;
        }
        if picked.iter().all(|h| (h.to[0] - to[0]).hypot(h.to[1] - to[1]) >= spacing) {
            picked.push(Handle::drag(from, to));
        }
    }
    picked
}
