//! The new-model dialog's state: the probed video, the crop being chosen and dragged, the
//! takes added beside it, and the folder the model is written in.

use std::path::PathBuf;

use crate::pixels::Rgba;

/// The new-model dialog: a probed video and the crop being chosen.
#[derive(Debug, Clone)]
pub struct NewModel {
    pub video: PathBuf,
    pub first: Option<Rgba>,
    pub width: u32,
    pub height: u32,
    pub fps: Option<f64>,
    pub frames: Option<usize>,
    /// Set when the video was cut short: training it would be refused.
    pub truncation: Option<crate::video::Truncation>,
    pub shape: CropShape,
    /// The crop's left and top edge (a box's or a rectangle's), source pixels.
    pub x: u32,
    pub y: u32,
    /// A box's side and margin.
    pub size: u32,
    pub margin: u32,
    /// A rectangle's width and height.
    pub w: u32,
    pub h: u32,
    /// The drag of the crop under way, if any.
    pub crop_drag: Option<CropDrag>,
    pub res: u32,
    pub quick: bool,
    /// Also fit the generator γ (for the gan method and detail on γ's frame; seconds).
    pub gan: bool,
    pub error: Option<String>,
    /// Where the model will be written, as typed or chosen.
    pub out: String,
    /// Whether that file can be written (`Err`: why not), once found out for `out` as it is.
    pub out_check: Option<(PathBuf, Result<(), crate::worker::JobError>)>,
    /// More takes of the character, trained with `video` (take 1) as one model: take 2 on.
    pub takes: Vec<AddedTake>,
}

impl NewModel {
    /// The dialog for `video` (not probed yet: no frame, size or count), with the defaults: the
    /// whole frame, 128², quick, no generator, no other take; the model written to `out`.
    pub fn new(video: PathBuf, out: String) -> Self {
        Self {
            video,
            first: None,
            width: 0,
            height: 0,
            fps: None,
            frames: None,
            truncation: None,
            shape: CropShape::Full,
            x: 0,
            y: 0,
            size: 0,
            margin: 0,
            w: 0,
            h: 0,
            crop_drag: None,
            res: 128,
            quick: true,
            gan: false,
            error: None,
            out,
            out_check: None,
            takes: Vec::new(),
        }
    }
}

/// A take added in the new-model dialog, and what its probe found.
#[derive(Debug, Clone, PartialEq)]
pub struct AddedTake {
    pub path: PathBuf,
    pub probe: TakeProbe,
}

/// What is known of an added take.
#[derive(Debug, Clone, PartialEq)]
pub enum TakeProbe {
    /// Its first frame is being read.
    Probing,
    Probed {
        width: u32,
        height: u32,
        frames: Option<usize>,
        truncation: Option<crate::video::Truncation>,
    },
    /// It cannot be read (why), or cannot be a take.
    Failed(String),
}

/// A drag of the new-model dialog's crop: what it moves and where it started. The crop
/// follows the pointer's whole way from the press, not the sum of each frame's rounded step
/// (steps under half a source pixel would be lost on a small clip).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropDrag {
    /// The rectangle's bottom-right corner (the drag started on it), not the whole crop.
    pub resize: bool,
    /// Where the button went down (points).
    pub origin: egui::Pos2,
    /// The crop's `x`, `y`, `w`, `h` then (source pixels).
    pub start: [u32; 4],
}

/// The kind of crop the new-model dialog cuts from the video.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CropShape {
    /// The source's whole frame (the default): its shape is the output's.
    Full,
    /// The largest centred square.
    Center,
    /// A square box with a margin around the person.
    Box,
    /// A rectangle of any shape.
    Rect,
}

impl NewModel {
    /// The crop the dialog's choices give, in the video's pixels.
    pub fn crop(&self) -> crate::video::Crop {
        use crate::video::Crop;
        match self.shape {
            CropShape::Full => Crop::Rect { x: 0, y: 0, w: self.width, h: self.height },
            CropShape::Center => Crop::Center,
            CropShape::Box => Crop::Box { x: self.x, y: self.y, size: self.size, margin: self.margin },
            CropShape::Rect => Crop::Rect { x: self.x, y: self.y, w: self.w, h: self.h },
        }
    }

    /// Every take trained, in order: the video, then the takes added.
    pub fn take_paths(&self) -> Vec<PathBuf> {
        std::iter::once(self.video.clone()).chain(self.takes.iter().map(|t| t.path.clone())).collect()
    }

    /// The takes file training reads when there are several takes (beside the model's file,
    /// as `chad train` writes it: `<model>.takes`), or `None` for one video.
    pub fn takes_file(&self) -> Option<PathBuf> {
        let out = PathBuf::from(self.out.trim());
        (!self.takes.is_empty() && !out.as_os_str().is_empty()).then(|| out.with_extension(crate::video::TAKES_EXT))
    }

    /// Why the takes cannot be trained as one model (yet), or `None`: one still being probed,
    /// one unreadable or cut short, or one whose frame size is not take 1's (one crop cuts
    /// every take, and a takes file refuses takes of different sizes).
    pub fn takes_refused(&self) -> Option<String> {
        for (i, take) in self.takes.iter().enumerate() {
            let (n, name) = (i + 2, take.path.display());
            match &take.probe {
                TakeProbe::Probing => return Some(format!("reading take {n} ({name})…")),
                TakeProbe::Failed(why) => return Some(format!("take {n} ({name}) cannot be trained: {why}; remove it")),
                TakeProbe::Probed { truncation: Some(t), .. } => {
                    return Some(format!("take {n} ({name}) was cut short ({t}); copy it again from its source, or remove it"));
                }
                &TakeProbe::Probed { width, height, .. } if (width, height) != (self.width, self.height) => {
                    return Some(format!(
                        "take {n} ({name}) is {width}×{height}, take 1 is {}×{}: the takes of one model share a frame size \
                         (one crop cuts them all); remove it, or convert it to {}×{}",
                        self.width, self.height, self.width, self.height
                    ));
                }
                TakeProbe::Probed { .. } => {}
            }
        }
        None
    }

    /// Frames in every take together, when every take's count is known.
    pub fn total_frames(&self) -> Option<usize> {
        let added = self.takes.iter().map(|t| match t.probe {
            TakeProbe::Probed { frames, .. } => frames,
            _ => None,
        });
        std::iter::once(self.frames).chain(added).sum()
    }
}
