//! Planar f32 images: `c` planes of `h × w` samples, each plane row-major, one plane after
//! another — the layout every CPU kernel (warp, flow, blend, texture) reads. The types carry
//! their shape, so a kernel takes one image instead of a slice beside loose `c, h, w`
//! arguments, and the length check happens once, where the image is made. Height and width
//! are kept apart: nothing here assumes a square frame.
//!
//! Beside the types, the pure image operations every layer shares: the bilinear warp and its
//! four-tap samplers ([`warp_cpu`], [`warp_bspline_cpu`], [`Bspline`]), and bilinear
//! resampling ([`resample`]).

mod cubic;
pub mod resample;
mod warp;

pub use cubic::{warp_bicubic_cpu, warp_bspline_cpu, Bspline};
pub use warp::warp_cpu;

/// An owned planar image `c × h × w`.
#[derive(Debug, Clone, PartialEq)]
pub struct Planar {
    c: usize,
    h: usize,
    w: usize,
    data: Vec<f32>,
}

/// A borrowed planar image `c × h × w`: what kernels take, so that callers lend their frames
/// instead of copying them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarRef<'a> {
    c: usize,
    h: usize,
    w: usize,
    data: &'a [f32],
}

impl Planar {
    /// `data` as `c` planes of `h × w`.
    ///
    /// # Panics
    /// If `data.len() != c * h * w`.
    #[must_use]
    pub fn new(data: Vec<f32>, c: usize, h: usize, w: usize) -> Self {
        assert_eq!(data.len(), c * h * w, "Planar: {} samples for {c} × {h} × {w}", data.len());
        Self { c, h, w, data }
    }

    /// `c` planes of `h × w` zeros.
    #[must_use]
    pub fn zeros(c: usize, h: usize, w: usize) -> Self {
        Self { c, h, w, data: vec![0.0; c * h * w] }
    }

    /// The image lent out.
    #[must_use]
    pub fn view(&self) -> PlanarRef<'_> {
        PlanarRef { c: self.c, h: self.h, w: self.w, data: &self.data }
    }

    /// The number of planes.
    #[must_use]
    pub fn c(&self) -> usize {
        self.c
    }

    /// The height in rows.
    #[must_use]
    pub fn h(&self) -> usize {
        self.h
    }

    /// The width in columns.
    #[must_use]
    pub fn w(&self) -> usize {
        self.w
    }

    /// The samples in one plane, `h · w`.
    #[must_use]
    pub fn hw(&self) -> usize {
        self.h * self.w
    }

    /// All samples, plane after plane.
    #[must_use]
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// All samples, writable (the shape stays).
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Plane `i`, `h × w` row-major.
    #[must_use]
    pub fn plane(&self, i: usize) -> &[f32] {
        let hw = self.hw();
        &self.data[i * hw..(i + 1) * hw]
    }

    /// The samples, giving up the shape (no copy).
    #[must_use]
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}

impl<'a> PlanarRef<'a> {
    /// `data` as `c` planes of `h × w`.
    ///
    /// # Panics
    /// If `data.len() != c * h * w`.
    #[must_use]
    pub fn new(data: &'a [f32], c: usize, h: usize, w: usize) -> Self {
        assert_eq!(data.len(), c * h * w, "PlanarRef: {} samples for {c} × {h} × {w}", data.len());
        Self { c, h, w, data }
    }

    /// The number of planes.
    #[must_use]
    pub fn c(self) -> usize {
        self.c
    }

    /// The height in rows.
    #[must_use]
    pub fn h(self) -> usize {
        self.h
    }

    /// The width in columns.
    #[must_use]
    pub fn w(self) -> usize {
        self.w
    }

    /// The samples in one plane, `h · w`.
    #[must_use]
    pub fn hw(self) -> usize {
        self.h * self.w
    }

    /// All samples, plane after plane.
    #[must_use]
    pub fn data(self) -> &'a [f32] {
        self.data
    }

    /// Plane `i`, `h × w` row-major.
    #[must_use]
    pub fn plane(self, i: usize) -> &'a [f32] {
        let hw = self.hw();
        &self.data[i * hw..(i + 1) * hw]
    }

    /// The same height and width as `other` (the plane counts may differ).
    #[must_use]
    pub fn same_size(self, other: PlanarRef<'_>) -> bool {
        (self.h, self.w) == (other.h, other.w)
    }

    /// An owned copy.
    #[must_use]
    pub fn to_planar(self) -> Planar {
        Planar { c: self.c, h: self.h, w: self.w, data: self.data.to_vec() }
    }
}

/// An image reads as its samples, plane after plane (the shape cannot change through it).
impl std::ops::Deref for Planar {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        &self.data
    }
}

impl std::ops::Deref for PlanarRef<'_> {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        self.data
    }
}

impl<'a> IntoIterator for &'a Planar {
    type Item = &'a f32;
    type IntoIter = std::slice::Iter<'a, f32>;

    fn into_iter(self) -> Self::IntoIter {
        self.data.iter()
    }
}

impl<'a> From<&'a Planar> for PlanarRef<'a> {
    fn from(image: &'a Planar) -> Self {
        image.view()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planes_follow_each_other_and_height_differs_from_width() {
        let img = Planar::new((0..24).map(|v| v as f32).collect(), 2, 3, 4);
        assert_eq!((img.c(), img.h(), img.w(), img.hw()), (2, 3, 4, 12));
        assert_eq!(img.plane(1)[0], 12.0);
        let view = img.view();
        assert_eq!(view.plane(0), &img.data()[..12]);
        assert_eq!(view.to_planar(), img);
        assert!(view.same_size(PlanarRef::new(&[0.0; 12], 1, 3, 4)));
        assert!(!view.same_size(PlanarRef::new(&[0.0; 12], 1, 4, 3)));
        assert_eq!(img.into_vec().len(), 24);
    }

    #[test]
    #[should_panic(expected = "samples for")]
    fn a_wrong_length_is_refused() {
        let _ = PlanarRef::new(&[0.0; 11], 1, 3, 4);
    }
}
