//! A saved pose (`chad pose --save POSE.json`): the reference key as typed (a source frame
//! number, or an image path relative to the pose file's folder) and the handles. The code is not
//! stored: it is solved again when the pose is used, so a pose stays valid for a retrained
//! model of the same clip.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Handle, PoseError};

/// The `format` field of a pose file.
pub const POSE_FORMAT: &str = "chad-pose";
/// Version of the pose file layout.
pub const POSE_VERSION: u32 = 1;

/// A pose file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseFile {
    pub format: String,
    pub version: u32,
    /// The reference key: a source frame number or an image path.
    pub from: String,
    pub handles: Vec<Handle>,
}

impl PoseFile {
    pub fn new(from: String, handles: Vec<Handle>) -> Self {
        Self { format: POSE_FORMAT.into(), version: POSE_VERSION, from, handles }
    }

    /// Writes the pose atomically.
    ///
    /// # Errors
    /// [`PoseError::File`] when the file cannot be written.
    pub fn save(&self, path: &Path) -> Result<(), PoseError> {
        let json = serde_json::to_vec_pretty(self).map_err(|e| PoseError::File { path: path.to_path_buf(), why: e.to_string() })?;
        crate::fs::write_atomic(path, &json).map_err(|e| PoseError::File { path: path.to_path_buf(), why: e.to_string() })
    }

    /// Reads a pose file and checks its format, version and handles (count, finite numbers).
    ///
    /// # Errors
    /// [`PoseError::File`] naming what is wrong.
    pub fn load(path: &Path) -> Result<Self, PoseError> {
        let err = |why: String| PoseError::File { path: path.to_path_buf(), why };
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let value: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| err(format!("not a CHAD pose (invalid JSON: {e})")))?;
        if value.get("format").and_then(serde_json::Value::as_str) != Some(POSE_FORMAT) {
            return Err(err("not a CHAD pose (no \"format\": \"chad-pose\")".into()));
        }
        let version = value.get("version").and_then(serde_json::Value::as_u64).unwrap_or(0);
        if version != u64::from(POSE_VERSION) {
            return Err(err(format!("a pose of version {version}; this CHAD Studio reads version {POSE_VERSION}")));
        }
        let pose: Self = serde_json::from_value(value).map_err(|e| err(format!("invalid pose: {e}")))?;
        if pose.handles.len() > super::MAX_HANDLES {
            return Err(err(format!("{} handles; a pose has at most {}", pose.handles.len(), super::MAX_HANDLES)));
        }
        // JSON numbers past f32's range read as infinities.
        if let Some(i) = pose.handles.iter().position(|h| h.from.iter().chain(&h.to).any(|v| !v.is_finite())) {
            return Err(err(format!("invalid pose: handle {i} has a coordinate too large for any frame")));
        }
        Ok(pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("p.json");
        let pose = PoseFile::new("12".into(), vec![Handle::drag([1.0, 2.0], [3.5, 2.0]), Handle::pin([9.0, 9.0])]);
        pose.save(&path)?;
        assert_eq!(PoseFile::load(&path)?, pose);
        std::fs::write(&path, r#"{"format":"chad-project","version":1}"#)?;
        assert!(PoseFile::load(&path).unwrap_err().to_string().contains("not a CHAD pose"));
        std::fs::write(&path, r#"{"format":"chad-pose","version":7,"from":"1","handles":[]}"#)?;
        assert!(PoseFile::load(&path).unwrap_err().to_string().contains("version 7"));
        std::fs::write(&path, r#"{"format":"chad-pose","version":1,"from":"1","handles":[{"from":[1,"x"],"to":[0,0]}]}"#)?;
        assert!(PoseFile::load(&path).unwrap_err().to_string().contains("invalid pose"));
        std::fs::write(&path, r#"{"format":"chad-pose","version":1,"from":"1","handles":[{"from":[1e39,2],"to":[0,0]}]}"#)?;
        assert!(PoseFile::load(&path).unwrap_err().to_string().contains("handle 0 has a coordinate too large"));
        Ok(())
    }
}
