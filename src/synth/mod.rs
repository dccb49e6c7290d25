//! Image synthesis (paper §3.3): detail transfer from real frames onto generated in-betweens.
//!
//! Pure CPU numerics on planar f32 images (`c × h × w`, values in [0, 1], as produced by
//! `pixels::planar`); no candle, no UI, nothing else from the crate.

pub mod blend;
pub mod flow;
pub mod knn;
pub mod metrics;
pub mod select;
pub mod texture;
