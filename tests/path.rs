//! Motion paths: Dijkstra against Floyd–Warshall, the kNN graph's links, manifold
//! paths that follow the data instead of cutting across, even arc-length steps, easing end
//! values and slopes, a C¹ spline through every key, and many keyframes end to end through
//! the `chad` binary with the frames at key times equal to the keys.

mod common;

use common::{chad, pngs};

use std::path::Path;

use chad::keys::{Key, Keyframe};
use chad::path::curve::{distance, CatmullRom, CENTRIPETAL};
use chad::path::graph::{dijkstra, KnnGraph};
use chad::path::resample::{smooth, Polyline};
use chad::path::{plan, Ease, HopCost, ManifoldOptions, PathKind, Segment, TimedKey};
use chad::rng::SplitMix64;

fn floyd_warshall(adj: &[Vec<(usize, f64)>]) -> Vec<Vec<f64>> {
    let n = adj.len();
    let mut d = vec![vec![f64::INFINITY; n]; n];
    for (i, list) in adj.iter().enumerate() {
        d[i][i] = 0.0;
        for &(j, w) in list {
            d[i][j] = d[i][j].min(w);
        }
    }
    for k in 0..n {
        for i in 0..n {
            for j in 0..n {
                if d[i][k] + d[k][j] < d[i][j] {
                    d[i][j] = d[i][k] + d[k][j];
                }
            }
        }
    }
    d
}

#[test]
fn dijkstra_matches_floyd_warshall_on_random_graphs() {
    let mut rng = SplitMix64::new(7);
    for _ in 0..30 {
        let n = 2 + rng.below(14);
        let mut adj = vec![Vec::new(); n];
        for (i, list) in adj.iter_mut().enumerate() {
            for j in 0..n {
                if i != j && rng.uniform() < 0.25 {
                    list.push((j, 0.1 + rng.uniform()));
                }
            }
        }
        let reference = floyd_warshall(&adj);
        for (from, row) in reference.iter().enumerate() {
            for (to, &best) in row.iter().enumerate() {
                match dijkstra(&adj, from, to) {
                    None => assert!(best.is_infinite(), "{from}→{to} should be reachable"),
                    Some((len, nodes)) => {
                        assert!((len - best).abs() < 1e-9, "{from}→{to}: {len} vs {best}");
                        assert_eq!((nodes[0], nodes[nodes.len() - 1]), (from, to));
                        let walked: f64 = nodes
                            .windows(2)
                            .map(|w| adj[w[0]].iter().filter(|e| e.0 == w[1]).map(|e| e.1).fold(f64::INFINITY, f64::min))
                            .sum();
                        assert!((walked - len).abs() < 1e-9, "the path's edges add up to its length");
                    }
                }
            }
        }
    }
}

#[test]
fn graph_links_consecutive_frames_and_nearest_neighbours() {
    // Frames jump around, so consecutive frames are rarely nearest neighbours.
    let mut rng = SplitMix64::new(3);
    let n = 20;
    let codes: Vec<f32> = (0..n * 3).map(|_| rng.uniform() as f32 * 10.0).collect();
    let segments: Vec<u32> = (0..n as u32).map(|i| i / 10).collect();
    let g = KnnGraph::build(&codes, 3, &segments, 1);
    let linked = |a: usize, b: usize| g.neighbours(a).iter().any(|e| e.0 == b) && g.neighbours(b).iter().any(|e| e.0 == a);
    for i in 1..n {
        if segments[i] == segments[i - 1] {
            assert!(linked(i - 1, i), "consecutive frames {} and {i} are linked", i - 1);
        }
    }
    for i in 0..n {
        let nearest = (0..n).filter(|&j| j != i).min_by(|&a, &b| {
            let d = |j: usize| chad::path::graph::sq_dist(g.code(i), g.code(j));
            d(a).total_cmp(&d(b))
        });
        assert!(linked(i, nearest.expect("a neighbour")), "frame {i} is linked to its nearest code");
    }
}

/// 60 codes on a 270° arc of radius 10 in a 6-dimensional Z (the rest zero).
fn arc() -> (Vec<f32>, Vec<Vec<f64>>) {
    let pts: Vec<Vec<f64>> = (0..60)
        .map(|i| {
            let a = 1.5 * std::f64::consts::PI * i as f64 / 59.0;
            vec![10.0 * a.cos(), 10.0 * a.sin(), 0.0, 0.0, 0.0, 0.0]
        })
        .collect();
    (pts.iter().flatten().map(|&v| v as f32).collect(), pts)
}

fn timed(code: &[f64], time: u32, training_index: Option<usize>) -> TimedKey {
    TimedKey { key: Key::new(Vec::new(), code.iter().map(|&v| v as f32).collect()), time, training_index }
}

fn rows(codes: &[f32], dim: usize) -> Vec<Vec<f64>> {
    codes.chunks(dim).map(|c| c.iter().map(|&v| f64::from(v)).collect()).collect()
}

#[test]
fn manifold_path_follows_the_video_not_the_chord() {
    let (codes, pts) = arc();
    let g = KnnGraph::build(&codes, 6, &[0; 60], 3);
    let keys = [timed(&pts[0], 0, Some(0)), timed(&pts[50], 40, Some(50))];
    for (s, cost) in [(0.0, HopCost::Distance), (1.0, HopCost::Distance), (0.5, HopCost::Squared)] {
        let opts = ManifoldOptions { smooth: s, cost, ..ManifoldOptions::default() };
        let plans = plan(&keys, &[Segment::new(PathKind::Manifold, Ease::Linear)], Some(&g), &opts).expect("plan");
        // Along the arc in order (skipping a neighbour where the chord is shorter), never across.
        let via = &plans[0].nodes;
        assert_eq!((via[0], via[via.len() - 1]), (0, 50));
        assert!(via.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= 3), "the path walks the arc: {via:?}");
        if cost == HopCost::Squared {
            assert_eq!(via, &(0..=50).collect::<Vec<_>>(), "squared hops visit every frame");
        }
        let zs = rows(&plans[0].codes, 6);
        assert_eq!(zs.len(), 39);
        for z in &zs {
            let r = (z[0] * z[0] + z[1] * z[1]).sqrt();
            assert!((r - 10.0).abs() < 0.2, "smooth {s}: in-between at radius {r}, off the arc");
        }
        // Even speed: equal steps in Z, keys included.
        let mut all = vec![pts[0].clone()];
        all.extend(zs);
        all.push(pts[50].clone());
        let steps: Vec<f64> = all.windows(2).map(|w| distance(&w[0], &w[1])).collect();
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!(steps.iter().all(|d| (d / mean - 1.0).abs() < 0.02), "steps {steps:?}");
    }
    // A key that is not a training code joins the graph through its nearest codes.
    let off = vec![10.5, 0.3, 0.0, 0.0, 0.0, 0.0];
    let keys = [timed(&off, 0, None), timed(&pts[50], 20, Some(50))];
    let plans = plan(&keys, &[Segment::new(PathKind::Manifold, Ease::Linear)], Some(&g), &ManifoldOptions::default()).expect("plan");
    assert_eq!(plans[0].nodes.first(), Some(&60), "the image key is a new node");
    assert!(plans[0].nodes[1..].iter().all(|&v| v <= 50));
    // The straight line cuts across: its midpoint is far inside the arc.
    let line = plan(&keys, &[Segment::default()], None, &ManifoldOptions::default()).expect("plan");
    let mid = &rows(&line[0].codes, 6)[9];
    assert!((mid[0] * mid[0] + mid[1] * mid[1]).sqrt() < 5.0);
}

#[test]
fn arc_length_resampling_gives_equal_steps() {
    // A parabola sampled very unevenly (bunched near the start).
    let pts: Vec<Vec<f64>> = (0..=400).map(|i| (i as f64 / 400.0).powi(3)).map(|t| vec![4.0 * t, 3.0 * t * t]).collect();
    let line = Polyline::new(pts);
    let samples: Vec<Vec<f64>> = (0..=37).map(|j| line.at(j as f64 / 37.0)).collect();
    let steps: Vec<f64> = samples.windows(2).map(|w| distance(&w[0], &w[1])).collect();
    let expected = line.length() / 37.0;
    assert!(steps.iter().all(|d| (d / expected - 1.0).abs() < 1e-3), "steps {steps:?}, expected {expected}");
    // Smoothing: 0 keeps the points, more moves corners towards a straight line, ends fixed.
    let zig: Vec<Vec<f64>> = (0..9).map(|i| vec![i as f64, if i % 2 == 0 { 0.0 } else { 1.0 }]).collect();
    assert_eq!(smooth(&zig, 0.0), zig);
    let wiggle = |p: &[Vec<f64>]| p.windows(2).map(|w| (w[1][1] - w[0][1]).abs()).sum::<f64>();
    let (a, b) = (smooth(&zig, 1.0), smooth(&zig, 10.0));
    assert!(wiggle(&b) < wiggle(&a) && wiggle(&a) < wiggle(&zig));
    assert_eq!((a[0].clone(), a[8].clone()), (zig[0].clone(), zig[8].clone()));
}

#[test]
fn easing_hits_the_ends_with_the_right_slopes() {
    let slope = |e: Ease, u: f64| {
        let h = 1e-6;
        let (lo, hi) = ((u - h).max(0.0), (u + h).min(1.0));
        (e.apply(hi) - e.apply(lo)) / (hi - lo)
    };
    for (e, start, end) in [(Ease::Linear, 1.0, 1.0), (Ease::EaseIn, 0.0, 1.0), (Ease::EaseOut, 1.0, 0.0), (Ease::EaseInOut, 0.0, 0.0)] {
        assert_eq!((e.apply(0.0), e.apply(1.0)), (0.0, 1.0), "{e}");
        assert!((slope(e, 0.0) - start).abs() < 1e-5, "{e}: f'(0) = {}", slope(e, 0.0));
        assert!((slope(e, 1.0) - end).abs() < 1e-5, "{e}: f'(1) = {}", slope(e, 1.0));
        let values: Vec<f64> = (0..=100).map(|i| e.apply(i as f64 / 100.0)).collect();
        assert!(values.windows(2).all(|w| w[1] >= w[0]), "{e} is monotone");
    }
}

#[test]
fn spline_passes_through_every_key_and_is_c1() {
    let mut rng = SplitMix64::new(11);
    let pts: Vec<Vec<f64>> = (0..6).map(|_| (0..4).map(|_| rng.normal() * 5.0).collect()).collect();
    let s = CatmullRom::new(&pts, CENTRIPETAL);
    assert_eq!(s.spans(), 5);
    for (i, p) in pts.iter().enumerate() {
        assert!(distance(&s.at(s.knot(i)), p) < 1e-9, "passes through point {i}");
    }
    for i in 1..5 {
        let (tau, h) = (s.knot(i), 1e-6);
        let left: Vec<f64> = s.at(tau).iter().zip(s.at(tau - h)).map(|(a, b)| (a - b) / h).collect();
        let right: Vec<f64> = s.at(tau + h).iter().zip(s.at(tau)).map(|(a, b)| (a - b) / h).collect();
        let scale = left.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(distance(&left, &right) < 1e-3 * scale, "tangent at key {i}: {left:?} vs {right:?}");
    }
    // Through the planner: no kink at interior keys with splines, a kink with straight lines.
    let keys: Vec<TimedKey> = pts.iter().enumerate().map(|(i, p)| timed(p, 200 * i as u32, None)).collect();
    let turn = |kind: PathKind| -> f64 {
        let plans = plan(&keys, &[Segment::new(kind, Ease::Linear); 5], None, &ManifoldOptions::default()).expect("plan");
        let (before, after) = (rows(&plans[1].codes, 4), rows(&plans[2].codes, 4));
        let (u, v): (Vec<f64>, Vec<f64>) =
            (pts[2].iter().zip(&before[198]).map(|(a, b)| a - b).collect(), after[0].iter().zip(&pts[2]).map(|(a, b)| a - b).collect());
        let dot: f64 = u.iter().zip(&v).map(|(a, b)| a * b).sum();
        dot / (distance(&u, &[0.0; 4]) * distance(&v, &[0.0; 4]))
    };
    assert!(turn(PathKind::Spline) > 0.98, "spline direction through the key: cos {}", turn(PathKind::Spline));
    assert!(turn(PathKind::Linear) < turn(PathKind::Spline));
    // Through two points only, the spline is the straight line.
    let two = CatmullRom::new(&pts[..2], CENTRIPETAL);
    let mid: Vec<f64> = pts[0].iter().zip(&pts[1]).map(|(a, b)| 0.5 * (a + b)).collect();
    assert!(distance(&two.eval(0, 0.5), &mid) < 1e-9);
}

#[test]
fn many_keyframes_through_the_cli_are_the_keys_at_their_times() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 32, 12, (8.0, 12.0), (1.5, 0.5))?;
    let pose = dir.path().join("pose.png");
    image::RgbImage::from_raw(32, 32, common::blob_frame(32, 20.0, 20.0)).expect("image").save(&pose)?;
    let model = dir.path().join("tiny.chad");
    let s = |p: &Path| p.to_str().unwrap_or_default().to_string();
    let out = common::train_tiny(&frames, &model, 6, 12, true);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let clip = chad::video::load_clip(&frames, &chad::video::Preprocess::default(), true, &mut |_, _| true)?;
    let frame = |n: u32| clip.frame(clip.kept_for_number(n).expect("frame")).to_vec();
    let read = |p: &Path| -> anyhow::Result<Vec<u8>> { Ok(image::open(p)?.to_rgb8().into_raw()) };

    // --keys, spline: times 0, 4, 7 → 8 files; files 1, 5 and 8 are the keys.
    let a = dir.path().join("a");
    let out = chad(&["interpolate", "--model", &s(&model), "--keys", "2@0,10@4,5@7", "--path", "spline", "--out", &s(&a)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&a), (1..=8).map(|i| format!("frame_{i:04}.png")).collect::<Vec<_>>());
    assert_eq!(read(&a.join("frame_0001.png"))?, frame(2));
    assert_eq!(read(&a.join("frame_0005.png"))?, frame(10));
    assert_eq!(read(&a.join("frame_0008.png"))?, frame(5));

    // --keys-file with comments and an image key, manifold paths with easing.
    let list = dir.path().join("keys.txt");
    std::fs::write(&list, format!("# blocking\n3@10\n{}@13   # a drawn pose\n11@19\n", pose.display()))?;
    let b = dir.path().join("b");
    let out = chad(&[
        "interpolate",
        "--model",
        &s(&model),
        "--keys-file",
        &s(&list),
        "--path",
        "manifold",
        "--ease",
        "ease-in-out",
        "--smooth",
        "0.5",
        "--out",
        &s(&b),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&b).len(), 10);
    assert_eq!(read(&b.join("frame_0001.png"))?, frame(3));
    let posed = chad::video::preprocess_image(&image::open(&pose)?.to_rgb8(), &clip.preprocess);
    assert_eq!(read(&b.join("frame_0004.png"))?, posed);
    assert_eq!(read(&b.join("frame_0010.png"))?, frame(11));

    // Every synthesis method keeps the keys pixel-exact and writes every frame.
    for method in ["gan", "detail", "crossfade"] {
        let m = dir.path().join(method);
        let out = chad(&[
            "interpolate",
            "--model",
            &s(&model),
            "--keys",
            "2@0,9@4",
            "--method",
            method,
            "--k",
            "2",
            "--size",
            "model",
            "--out",
            &s(&m),
        ]);
        assert!(out.status.success(), "{method}: {}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(pngs(&m).len(), 5, "{method}");
        assert_eq!(read(&m.join("frame_0001.png"))?, frame(2), "{method}");
        assert_eq!(read(&m.join("frame_0005.png"))?, frame(9), "{method}");
    }

    // Times that do not increase: non-zero exit, a clear message, no files.
    let bad = dir.path().join("bad");
    let out = chad(&["interpolate", "--model", &s(&model), "--keys", "2@0,9@5,4@5", "--out", &s(&bad)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("times must increase"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(pngs(&bad).is_empty());
    Ok(())
}

/// A footage path is drawn hop by hop between the real frames it passes: each
/// in-between is its hop's two frames blended by the method (here the cross-fade, so the
/// expectation is computed by hand from the clip's frames), it is exactly a real frame where
/// it lands on a node, and `auto` takes it for keys far apart but not for near ones.
#[test]
fn footage_paths_are_drawn_between_the_real_frames_they_pass() -> anyhow::Result<()> {
    use chad::inbetween::{Method, Render};
    use chad::path::{model_graph, render, routes, Reason};
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = chad::model::Model::load(model_path)?;
    let clip = chad::video::load_clip(frames, &model.meta.preprocess, true, &mut |_, _| true)?;
    let res = model.meta.res();
    let key = |i: usize, time: u32| TimedKey { key: Key::from_clip(&clip, i, model.code(i).to_vec()), time, training_index: Some(i) };
    let keys = [key(0, 0), key(9, 13)];
    let graph = model_graph(&model, 2);
    let seg = [Segment::new(PathKind::Footage, Ease::Linear)];
    let plans = plan(&keys, &seg, Some(&graph), &ManifoldOptions::default())?;
    let p = &plans[0];
    assert_eq!((p.kind, p.reason), (PathKind::Footage, Reason::Chosen));
    assert_eq!((p.nodes[0], p.nodes[p.nodes.len() - 1]), (0, 9));
    assert!(p.nodes.len() > 2, "the blob's path passes frames between the keys: {:?}", p.nodes);
    assert_eq!(p.hops.iter().map(|h| h.len).sum::<usize>(), 12);
    let how = Render { clip: Some(&clip), ..Render::new(Method::Crossfade) };
    let out = render(Some(&model), model.meta.res(), &keys, &plans, &how)?;
    assert_eq!(out.len(), 14);
    assert_eq!(out[0], chad::pixels::planar(clip.frame(0), res));
    assert_eq!(out[13], chad::pixels::planar(clip.frame(9), res));
    for h in &p.hops {
        let (a, b) = (chad::pixels::planar(clip.frame(p.nodes[h.from]), res), chad::pixels::planar(clip.frame(p.nodes[h.from + 1]), res));
        for i in h.start..h.start + h.len {
            let u = p.weights[i];
            let want: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (1.0 - u) * x + u * y).collect();
            let worst = out[i + 1].iter().zip(&want).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
            assert!(worst < 1e-5, "in-between {i} (hop {}, u {u}) is not its hop's frames blended: {worst}", h.from);
        }
    }
    // Each hop is drawn between its two frames without the footage's tangents: the graph
    // linked them because they look alike, not because the footage runs from one to the other.
    let hops = chad::path::spans(Some(&model), Some(&clip), &keys[0].key, &keys[1].key, p)?;
    assert_eq!(hops.len(), p.hops.len());
    assert!(hops.iter().all(|(a, b, _)| a.footage.is_none() && b.footage.is_none()));
    assert!(keys[0].key.footage.is_some(), "the key itself keeps its footage");
    // Without the clip a footage path says what it needs.
    let err = render(Some(&model), model.meta.res(), &keys, &plans, &Render::new(Method::Crossfade)).expect_err("needs the frames");
    assert!(err.to_string().contains("training frames"), "{err}");
    // `auto`: keys of one stretch within reach keep the straight line.
    let auto = [Segment::new(PathKind::Auto, Ease::Linear)];
    assert_eq!(routes(&keys, &auto, Some(&graph)), vec![(PathKind::Linear, Reason::Near)]);
    Ok(())
}

/// Two takes of one blob (its first moves it from the left to the middle, the second on to the
/// right) trained as one model: keys name a take and a frame, and a footage path from a key of
/// take 1 to one of take 2 passes real frames of both, crossing where their poses meet.
#[test]
fn a_footage_path_crosses_from_one_take_to_another_where_their_poses_meet() -> anyhow::Result<()> {
    use chad::video::{split_number, TAKE_STRIDE};
    let dir = tempfile::tempdir()?;
    let (first_dir, second_dir) = (dir.path().join("one"), dir.path().join("two"));
    std::fs::create_dir(&first_dir)?;
    std::fs::create_dir(&second_dir)?;
    let one = common::blob_folder(&first_dir, 32, 10, (6.0, 16.0), (1.5, 0.0))?;
    let two = common::blob_folder(&second_dir, 32, 10, (18.0, 16.0), (1.5, 0.0))?;
    let model = dir.path().join("two_takes.chad");
    let s = |p: &Path| p.to_str().unwrap_or_default().to_string();
    let (v1, v2, m) = (s(&one), s(&two), s(&model));
    let args = ["train", "--video", &v1, "--video", &v2, "--out", &m, "--z", "6", "--batch", "8", "--start-frames", "8"];
    let out = chad(&[&args[..], &["--final-epochs", "2", "--field-res", "8", "--quiet"]].concat());
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let list = dir.path().join("two_takes.takes");
    assert_eq!(chad::video::read_takes(&list)?, vec![one, two]);
    let info = String::from_utf8_lossy(&chad(&["info", &m]).stdout).into_owned();
    assert!(info.contains("take 1") && info.contains("(10 training frames; keys 1:N)") && info.contains("keys 2:N"), "{info}");
    let info = String::from_utf8_lossy(&chad(&["info", &s(&list)]).stdout).into_owned();
    assert!(info.contains("take 2      ") && info.contains("(10 frames; keys 2:N)"), "{info}");

    let (trained, _) = chad::model::Model::load(&model)?;
    // The takes are stretches: take 2's frames are numbered 1:N + TAKE_STRIDE, in a segment
    // of their own.
    assert_eq!(trained.meta.numbers.iter().filter(|&&n| n >= TAKE_STRIDE).count(), 10);
    assert_eq!(trained.meta.segments.iter().collect::<std::collections::BTreeSet<_>>().len(), 2);
    let wanted: Vec<Keyframe> = vec!["1:2".parse()?, "2:9".parse()?];
    let keys = chad::keys::resolve(&trained, &wanted, || Ok(list.clone()))?;
    let timed: Vec<TimedKey> = keys
        .into_iter()
        .zip([0, 12])
        .zip(&wanted)
        .map(|((key, time), k)| TimedKey { key, time, training_index: chad::path::training_index(&trained, k) })
        .collect();
    let graph = chad::path::model_graph(&trained, 4);
    let kind = PathKind::Footage;
    let plans = plan(&timed, &[Segment::new(kind, Ease::Linear)], Some(&graph), &ManifoldOptions::default())?;
    let takes: Vec<u32> = plans[0].nodes.iter().map(|&v| split_number(trained.meta.numbers[v]).0).collect();
    assert_eq!((takes.first(), takes.last()), (Some(&1), Some(&2)), "{kind:?}: {takes:?}");
    assert!(takes.iter().filter(|&&t| t == 1).count() > 1 && takes.iter().filter(|&&t| t == 2).count() > 1, "{kind:?}: {takes:?}");
    assert_eq!(plans[0].kind, PathKind::Footage, "{kind:?}");
    // Through the command line: the keys are the takes' own frames.
    let seq = dir.path().join("seq");
    let out = chad(&["interpolate", "--model", &m, "--keys", "1:2@0,2:9@12", "--path", "footage", "--size", "model", "--out", &s(&seq)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&seq).len(), 13);
    let first = image::open(seq.join("frame_0001.png"))?.to_rgb8();
    let clip = chad::video::load_clip(&list, &trained.meta.preprocess, true, &mut |_, _| true)?;
    assert_eq!(first.into_raw(), clip.frame(clip.kept_for_number(2).expect("1:2")));
    let last = image::open(seq.join("frame_0013.png"))?.to_rgb8();
    assert_eq!(last.into_raw(), clip.frame(clip.kept_for_number(TAKE_STRIDE + 9).expect("2:9")));
    Ok(())
}

/// Via frames: a segment given via frames takes the footage path through them, in
/// order, wherever they lie (here past the second key and back), on `auto` as on a chosen
/// footage path; the manifold path passes them too. Through the command line `--via` and the
/// keys file's via column give the same sequence, and a via frame the model does not know is
/// refused before anything is written.
#[test]
fn a_segment_passes_its_via_frames_in_order() -> anyhow::Result<()> {
    use chad::path::{Reason, Via};
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = chad::model::Model::load(model_path)?;
    let clip = chad::video::load_clip(frames, &model.meta.preprocess, true, &mut |_, _| true)?;
    let key = |i: usize, time: u32| TimedKey { key: Key::from_clip(&clip, i, model.code(i).to_vec()), time, training_index: Some(i) };
    let keys = [key(1, 0), key(3, 13)];
    let graph = chad::path::model_graph(&model, 2);
    let opts = ManifoldOptions::default();
    for kind in [PathKind::Auto, PathKind::Footage, PathKind::Manifold, PathKind::Linear] {
        let seg = [Segment::new(kind, Ease::Linear).via(Via::new(&[8, 5])?)];
        let p = &plan(&keys, &seg, Some(&graph), &opts)?[0];
        let want = if kind == PathKind::Manifold { PathKind::Manifold } else { PathKind::Footage };
        assert_eq!((p.kind, p.reason), (want, Reason::Via), "{kind}");
        // 8 is passed, and 5 after it (the path may pass 5 on its way out too).
        let at8 = p.nodes.iter().position(|&v| v == 8).unwrap_or_else(|| panic!("{kind}: 8 is not passed: {:?}", p.nodes));
        assert!(p.nodes[at8..].contains(&5), "{kind}: 5 after 8 in {:?}", p.nodes);
        assert_eq!((p.nodes[0], p.nodes[p.nodes.len() - 1]), (1, 3), "{kind}");
        // Along the blob's stretch the graph links neighbours: the path walks out to 8 and back.
        assert!(p.nodes.windows(2).all(|w| w[0] != w[1]), "{kind}: no hop of zero length: {:?}", p.nodes);
        if kind != PathKind::Manifold {
            assert_eq!(p.hops.iter().map(|h| h.len).sum::<usize>(), 12, "{kind}");
        }
    }
    // Without via frames `auto` keeps the line for these near keys.
    let plain = plan(&keys, &[Segment::new(PathKind::Auto, Ease::Linear)], Some(&graph), &opts)?;
    assert_eq!(plain[0].kind, PathKind::Linear);
    // A via frame that is no node of the graph is named.
    let bad = [Segment::new(PathKind::Auto, Ease::Linear).via(Via::new(&[4, 99])?)];
    let err = plan(&keys, &bad, Some(&graph), &opts).expect_err("99 is no training frame");
    assert!(err.to_string().contains("via frame 2"), "{err}");

    let dir = tempfile::tempdir()?;
    let s = |p: &Path| p.to_str().unwrap_or_default().to_string();
    let m = s(model_path);
    let (flag, column) = (dir.path().join("flag"), dir.path().join("column"));
    let common = ["interpolate", "--model", &m, "--method", "crossfade", "--size", "model"];
    let out = chad(&[&common[..], &["--keys", "1@0,3@13", "--via", "1:8", "--via", "1:5", "--out", &s(&flag)]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("via frames"), "{}", String::from_utf8_lossy(&out.stdout));
    let file = dir.path().join("keys.txt");
    std::fs::write(&file, "1@0  8, 5   # out to 8 and back\n3@13\n")?;
    let out = chad(&[&common[..], &["--keys-file", &s(&file), "--out", &s(&column)]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&flag).len(), 14);
    assert_eq!(pngs(&flag), pngs(&column));
    for name in pngs(&flag) {
        assert_eq!(std::fs::read(flag.join(&name))?, std::fs::read(column.join(&name))?, "{name}");
    }
    let refused = dir.path().join("refused");
    let out = chad(&[&common[..], &["--keys", "1@0,3@13", "--via", "1:40", "--out", &s(&refused)]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("via frame 40 is out of range"), "{err}");
    let out = chad(&[&common[..], &["--keys", "1@0,3@13", "--via", "2:5", "--out", &s(&refused)]].concat());
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("segment 2"));
    assert!(pngs(&refused).is_empty());
    Ok(())
}
