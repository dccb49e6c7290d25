//! Reader for animated GIFs, via the image crate's GIF decoder.
//!
//! The decoder already composites each frame onto the full canvas (honouring
//! disposal), so every frame comes out full-size; alpha is dropped (a fully
//! transparent pixel becomes black), since the model works on RGB.
//!
//! A GIF keeps no frame count, so a file cut short shows only when the decoder runs out of
//! data inside a frame: the frames before are handed out, the stream ends there, and
//! [`SourceInfo::truncation`] says how many were read. At a clean end `frame_count` is set.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use image::codecs::gif::GifDecoder;
use image::{AnimationDecoder, Frames, ImageDecoder};

use super::error::VideoError;
use super::source::{FrameSource, SourceFrame, SourceInfo, SourceKind, Truncation};

/// Frames of an animated GIF, numbered from 0.
pub struct GifSource {
    info: SourceInfo,
    frames: Frames<'static>,
    first: Option<image::RgbImage>,
    next: u32,
}

/// Whether the decoder stopped because the data ran out (the file was cut short), rather
/// than because the data is wrong.
fn ends_early(e: &image::ImageError) -> bool {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        let eof_io = c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::UnexpectedEof);
        // The gif crate's own variant, which the image crate wraps without re-exporting.
        if eof_io || c.to_string() == "Unexpected End of File" {
            return true;
        }
        cause = c.source();
    }
    false
}

fn rgba_to_rgb(img: image::RgbaImage) -> image::RgbImage {
    image::DynamicImage::ImageRgba8(img).to_rgb8()
}

impl GifSource {
    /// Opens the file and decodes the first frame (to learn the frame delay).
    pub fn open(path: &Path) -> Result<Self, VideoError> {
        let file = File::open(path).map_err(|e| VideoError::io(path, e))?;
        let decoder = GifDecoder::new(BufReader::new(file)).map_err(|e| VideoError::corrupt(path, None, e))?;
        let (width, height) = decoder.dimensions();
        let mut frames = decoder.into_frames();
        let first = frames.next().ok_or_else(|| VideoError::corrupt(path, None, "the GIF holds no frames"))?.map_err(|e| {
            if ends_early(&e) {
                VideoError::CutShort { path: path.to_path_buf(), truncation: Truncation { readable: 0, promised: None } }
            } else {
                VideoError::corrupt(path, Some(0), e)
            }
        })?;
        let (num, den) = first.delay().numer_denom_ms();
        let fps = (num > 0).then(|| 1000.0 * f64::from(den) / f64::from(num));
        Ok(Self {
            info: SourceInfo::whole(path.to_path_buf(), SourceKind::Gif, (width, height), None, fps),
            frames,
            first: Some(rgba_to_rgb(first.into_buffer())),
            next: 0,
        })
    }
}

impl FrameSource for GifSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        let image = match self.first.take() {
            Some(img) => img,
            None if self.info.truncation.is_some() => return Ok(None),
            None => match self.frames.next() {
                None => {
                    self.info.frame_count = Some(self.next as usize);
                    return Ok(None);
                }
                Some(Err(e)) if ends_early(&e) => {
                    self.info.truncation = Some(Truncation { readable: self.next as usize, promised: None });
                    return Ok(None);
                }
                Some(Err(e)) => return Err(VideoError::corrupt(&self.info.path, Some(self.next), e)),
                Some(Ok(f)) => rgba_to_rgb(f.into_buffer()),
            },
        };
        let number = self.next;
        self.next += 1;
        Ok(Some(SourceFrame { number, image }))
    }
}
