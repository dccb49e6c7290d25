//! How a video's coded pictures are turned to be shown upright.
//!
//! A phone records its sensor's landscape pictures and stores the way the phone was held as a
//! display matrix in the MP4 track header (`tkhd`): a portrait video is 1920×1080 coded with a
//! 90° matrix. Players turn the pictures by it; so does every reader here, so that the clip's
//! size, its crop, training, keys and export are all upright. The matrix is one of the eight
//! turns and mirrors of a rectangle (any other angle is taken to the nearest quarter turn).

use serde::{Deserialize, Serialize};

/// A turn by quarter turns clockwise, after an optional mirror left to right: the display
/// matrix's linear part, as a signed permutation `[[a, c], [b, d]]` taking a coded pixel
/// `(x, y)` to `(a·x + c·y, b·x + d·y)` (shifted into the picture).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Orientation {
    /// Quarter turns clockwise: 0, 1, 2 or 3.
    pub quarter_turns: u8,
    /// Mirrored left to right before the turn.
    pub mirrored: bool,
}

impl Orientation {
    /// Shown as stored.
    pub const UPRIGHT: Self = Self { quarter_turns: 0, mirrored: false };

    /// From a clockwise angle in degrees (taken to the nearest quarter turn) and a mirror.
    pub fn new(degrees_clockwise: f64, mirrored: bool) -> Self {
        let q = (degrees_clockwise / 90.0).round().rem_euclid(4.0) as u8;
        Self { quarter_turns: q % 4, mirrored }
    }

    /// From an MP4 track header's matrix entries `a, b, c, d` (16.16 fixed point; the
    /// translation is ignored: the picture is shifted back into place).
    pub fn from_matrix(a: i32, b: i32, c: i32, d: i32) -> Self {
        let (a, b, c, d) = (f64::from(a), f64::from(b), f64::from(c), f64::from(d));
        let mirrored = a * d - b * c < 0.0;
        // Undo the mirror (x → −x, the first column's sign) and read the turn that is left.
        let (a, b) = if mirrored { (-a, -b) } else { (a, b) };
        if a == 0.0 && b == 0.0 {
            return Self::UPRIGHT;
        }
        Self::new(b.atan2(a).to_degrees(), mirrored)
    }

    /// The clockwise angle in degrees.
    pub fn degrees(self) -> u16 {
        u16::from(self.quarter_turns) * 90
    }

    /// Whether the picture is shown as stored.
    pub fn is_upright(self) -> bool {
        self == Self::UPRIGHT
    }

    /// Whether width and height trade places.
    pub fn swaps_sides(self) -> bool {
        self.quarter_turns % 2 == 1
    }

    /// The shown size of a coded `(width, height)`.
    pub fn shown_size(self, (w, h): (u32, u32)) -> (u32, u32) {
        if self.swaps_sides() {
            (h, w)
        } else {
            (w, h)
        }
    }

    /// The signed permutation `[a, b, c, d]` (see the type).
    fn matrix(self) -> [i64; 4] {
        // The turn: (1,0,0,1), (0,1,−1,0), (−1,0,0,−1), (0,−1,1,0).
        let [a, b, c, d] = match self.quarter_turns % 4 {
            0 => [1, 0, 0, 1],
            1 => [0, 1, -1, 0],
            2 => [-1, 0, 0, -1],
            _ => [0, -1, 1, 0],
        };
        // After a mirror of x: the first column's sign flips.
        if self.mirrored {
            [-a, -b, c, d]
        } else {
            [a, b, c, d]
        }
    }

    /// The picture as shown.
    pub fn apply(self, img: image::RgbImage) -> image::RgbImage {
        if self.is_upright() {
            return img;
        }
        let (w, h) = (i64::from(img.width()), i64::from(img.height()));
        let [a, b, c, d] = self.matrix();
        // Shift so that the smallest shown coordinate is 0.
        let ox = -(a.min(0) * (w - 1) + c.min(0) * (h - 1));
        let oy = -(b.min(0) * (w - 1) + d.min(0) * (h - 1));
        let (sw, sh) = self.shown_size((img.width(), img.height()));
        let mut out = image::RgbImage::new(sw, sh);
        for (x, y, p) in img.enumerate_pixels() {
            let (x, y) = (i64::from(x), i64::from(y));
            let (sx, sy) = (a * x + c * y + ox, b * x + d * y + oy);
            out.put_pixel(sx as u32, sy as u32, *p);
        }
        out
    }
}

impl std::fmt::Display for Orientation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.quarter_turns % 4, self.mirrored) {
            (0, false) => write!(f, "none"),
            (0, true) => write!(f, "mirrored left to right"),
            (_, false) => write!(f, "{}° clockwise", self.degrees()),
            (_, true) => write!(f, "mirrored left to right, then {}° clockwise", self.degrees()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::imageops;

    fn picture() -> image::RgbImage {
        image::RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8 * 40, y as u8 * 80, (x * 3 + y) as u8]))
    }

    #[test]
    fn the_eight_matrices_turn_the_picture_as_image_does() {
        let one = 0x1_0000;
        let img = picture();
        type Matrix = (i32, i32, i32, i32);
        let cases: [(Matrix, image::RgbImage, &str); 8] = [
            ((one, 0, 0, one), img.clone(), "none"),
            // The portrait phone's matrix: (0, 1, −1, 0).
            ((0, one, -one, 0), imageops::rotate90(&img), "90° clockwise"),
            ((-one, 0, 0, -one), imageops::rotate180(&img), "180° clockwise"),
            ((0, -one, one, 0), imageops::rotate270(&img), "270° clockwise"),
            ((-one, 0, 0, one), imageops::flip_horizontal(&img), "mirrored left to right"),
            ((0, -one, -one, 0), imageops::rotate90(&imageops::flip_horizontal(&img)), "mirrored left to right, then 90° clockwise"),
            ((one, 0, 0, -one), imageops::rotate180(&imageops::flip_horizontal(&img)), "mirrored left to right, then 180° clockwise"),
            ((0, one, one, 0), imageops::rotate270(&imageops::flip_horizontal(&img)), "mirrored left to right, then 270° clockwise"),
        ];
        for ((a, b, c, d), want, name) in cases {
            let o = Orientation::from_matrix(a, b, c, d);
            assert_eq!(o.to_string(), name, "matrix {a} {b} {c} {d}");
            assert_eq!(o.shown_size((5, 3)), (want.width(), want.height()), "{name}");
            assert_eq!(o.apply(img.clone()), want, "{name}");
        }
    }

    #[test]
    fn a_scaled_or_slightly_off_matrix_takes_the_nearest_quarter_turn() {
        // Scaled by 2, and 89° instead of 90°.
        assert_eq!(Orientation::from_matrix(0, 2 << 16, -(2 << 16), 0), Orientation::new(90.0, false));
        let (s, c) = 89f64.to_radians().sin_cos();
        let f = |v: f64| (v * 65536.0).round() as i32;
        assert_eq!(Orientation::from_matrix(f(c), f(s), f(-s), f(c)).degrees(), 90);
        assert_eq!(Orientation::new(-90.0, false).degrees(), 270);
        assert_eq!(Orientation::from_matrix(0, 0, 0, 0), Orientation::UPRIGHT);
    }
}
