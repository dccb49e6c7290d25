//! The flags of `chad interpolate` map onto the library's settings.
use super::*;
use clap::Parser;

#[derive(Parser)]
struct Cmd {
    #[command(flatten)]
    args: InterpolateArgs,
}

#[test]
fn flag_defaults_are_the_library_defaults() {
    let Cmd { args } = Cmd::parse_from(["chad", "--model", "m.chad", "--out", "out", "--keys", "1@0,2@3"]);
    let (detail, want) = (args.detail(), DetailParams::default());
    assert_eq!(
        (detail.k, detail.alpha, detail.beta, detail.lambda, detail.align, detail.structure),
        (want.k, want.alpha, want.beta, want.lambda, want.align, want.structure)
    );
    assert_eq!(args.manifold(), ManifoldOptions::default());
    assert_eq!(args.warp().ok(), Some(WarpOptions::default()));
    assert_eq!((args.method, args.path, args.ease), (Method::default(), PathKind::default(), Ease::default()));
    // The other motion with no more flags: its own defaults.
    let manifold = parse(&["--motion", "manifold"]).warp().ok();
    assert_eq!(manifold, Some(WarpOptions { motion: Motion::of(MotionKind::Manifold), ..WarpOptions::default() }));
}

fn parse(flags: &[&str]) -> InterpolateArgs {
    let base = ["chad", "--model", "m.chad", "--out", "out", "--keys", "1@0,2@3"];
    Cmd::parse_from(base.iter().chain(flags)).args
}

/// Each motion's flags set that motion's options; a flag of the other motion, or a key flow
/// where none is computed, is an error that names the motion it needs.
#[test]
fn motion_flags_map_onto_the_motion_and_foreign_ones_are_refused() {
    let flow = parse(&["--splat", "false", "--fallback", "false", "--tangents", "false", "--key-flow", "fine"]).warp().ok();
    let want = FlowMotion { key_flow: KeyFlow::Fine, splat: false, fallback: false, tangents: false };
    assert_eq!(flow.map(|w| w.motion), Some(Motion::Flow(want)));
    let paper = parse(&["--motion", "manifold", "--refine", "false", "--sampling", "bilinear", "--keep-texture", "false"]).warp().ok();
    assert_eq!(paper, Some(WarpOptions { refiner: true, ..WarpOptions::PLAIN }));
    let fine = parse(&["--motion", "manifold", "--key-flow", "fine"]).warp().ok().map(|w| w.motion);
    assert_eq!(fine, Some(Motion::Manifold(ManifoldMotion { refine: Some(KeyFlow::Fine) })));
    for (flags, needs) in [
        (&["--refine", "true"][..], "--motion manifold"),
        (&["--motion", "flow", "--refine", "false"], "--motion manifold"),
        (&["--motion", "manifold", "--splat", "true"], "--motion flow"),
        (&["--motion", "manifold", "--fallback", "false"], "--motion flow"),
        (&["--motion", "manifold", "--tangents", "true"], "--motion flow"),
        (&["--motion", "manifold", "--refine", "false", "--key-flow", "fast"], "--refine true"),
    ] {
        let err = parse(flags).warp().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains(needs), "{flags:?}: {err:?}");
    }
}
