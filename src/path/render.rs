//! Drawing planned segments: every output frame from the first key to the last at the
//! model's size ([`render`]), and the spans a segment is drawn as ([`spans`]): one from key to
//! key, or on a footage path one per hop between the real frames it passes.

use super::draw::{segment, At, Drawer};
use super::{PathError, SegmentPlan, TimedKey};
use crate::inbetween::Render;
use crate::keys::Key;
use crate::model::Model;
use crate::pixels::planar;
use crate::video::Clip;

/// Renders planned segments: every output frame from the first key's time to the last
/// (planar f32, `res × res`, the model's resolution), keys included and pixel-exact, each
/// segment by [`segment`] at the model's size. Without a model (keys with empty codes,
/// straight paths) by the methods that need none.
pub fn render(
    model: Option<&Model>,
    res: usize,
    keys: &[TimedKey],
    plans: &[SegmentPlan],
    how: &Render,
) -> Result<Vec<Vec<f32>>, PathError> {
    let mut frames = Vec::new();
    if let Some(first) = keys.first() {
        frames.push(planar(&first.key.pixels, res));
    }
    let d = Drawer { model, res, how };
    for (pair, plan) in keys.windows(2).zip(plans) {
        segment(&d, (&pair[0].key, &pair[1].key), plan, At::Model, &mut |f| {
            frames.push(f.pixels.into_vec());
            true
        })?;
        frames.push(planar(&pair[1].key.pixels, res));
    }
    Ok(frames)
}

/// What node `p` of a planned path is: key A (the first), key B (the last), or the training
/// frame it passes. The one map from a path's nodes to its pictures, at any size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Node {
    A,
    B,
    Frame(usize),
}

impl Node {
    pub(super) fn of(plan: &SegmentPlan, p: usize) -> Self {
        match p {
            0 => Self::A,
            p if p + 1 >= plan.nodes.len() => Self::B,
            p => Self::Frame(plan.nodes[p]),
        }
    }
}

/// The spans a planned segment from `a` to `b` is drawn as: one, from key to key, or on a
/// footage path one per hop between two of its nodes (real frames of `clip`, the keys at the
/// ends), each with the range of the segment's in-betweens it holds. The nodes carry the
/// model's codes, or none without a model (keys drawn without codes).
///
/// # Errors
/// A footage path without the training clip.
pub fn spans(
    model: Option<&Model>,
    clip: Option<&Clip>,
    a: &Key,
    b: &Key,
    plan: &SegmentPlan,
) -> Result<Vec<(Key, Key, std::ops::Range<usize>)>, PathError> {
    if plan.hops.is_empty() {
        return Ok(vec![(a.clone(), b.clone(), 0..plan.weights.len())]);
    }
    let clip = clip.ok_or(PathError::NoFootage)?;
    let node = |p: usize| -> Result<Key, PathError> {
        match Node::of(plan, p) {
            Node::A => Ok(a.clone()),
            Node::B => Ok(b.clone()),
            Node::Frame(j) => {
                if j >= clip.len() {
                    return Err(PathError::Internal("a footage node is not a training frame"));
                }
                // Without a model the keys are drawn without codes (k = 0), and so are the
                // real frames between them: a hop between two of them is the straight line.
                Ok(Key::new(clip.frame(j).to_vec(), model.map_or_else(Vec::new, |m| m.code(j).to_vec())))
            }
        }
    };
    // A hop is drawn without the footage's tangents: the graph links frames because they
    // look alike, and the footage between them (when they lie in one stretch) went elsewhere,
    // so the footage's motion at either end says nothing of the hop, and those tangents,
    // scaled to the frames between them, tore the picture (`docs/results.md`, far keys).
    let plain = |k: Key| Key { footage: None, ..k };
    plan.hops.iter().map(|h| Ok((plain(node(h.from)?), plain(node(h.from + 1)?), h.start..h.start + h.len))).collect()
}
