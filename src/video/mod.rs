//! Frame sources: read a clip (folder of numbered frames, MP4/H.264 in-process,
//! GIF, anything else through ffmpeg), crop it to a square, resample it to the
//! model resolution and drop held (repeated) frames.
//!
//! The entry points are [`load_clip`] (whole pipeline -> [`Clip`]) and
//! [`open_source`] (just the frames, for previews). One reader per file, and one writer:
//! [`write_mp4`] (H.264 through ffmpeg, for exports).

mod clip;
mod error;
mod ffmpeg;
mod folder;
mod gif;
mod held;
mod mp4_boxes;
mod mp4_encode;
mod mp4_h264;
mod mp4_tables;
mod orient;
mod preprocess;
mod sniff;
mod source;
mod takes;
mod timing;

pub use clip::{kept_for_number, load_clip, load_clip_from, load_clip_with, shown, Clip, OnTruncated};
pub use error::VideoError;
pub use ffmpeg::{ffmpeg_available, ffmpeg_program, FfmpegSource};
pub use folder::{number_in_name, FolderSource};
pub use gif::GifSource;
pub use held::{is_held, mean_abs_diff, HELD_THRESHOLD};
pub use mp4_encode::{write_mp4, Mp4Error};
pub use mp4_h264::Mp4Source;
pub use orient::Orientation;
pub use preprocess::{axis_weights, crop_area, crop_rect, crop_resampled, preprocess_image, Crop, Preprocess, SUPPORTED_RES};
pub use source::{
    open_source, open_source_with, source_pictures, source_pictures_with, survey_source, FrameSource, NumberGap, SourceFrame, SourceInfo,
    SourceKind, Truncation,
};
pub use takes::{
    number_label, parse_number, read_takes, split_number, take_number, write_takes, Take, TakesSource, TAKES_EXT, TAKE_STRIDE,
};
