//! A session's posed keys: the handles the editor wants posed, each pose solved once on the
//! manifold and cached (a failed solve too), and a posed key drawn at the output size.

use std::sync::Arc;

use super::{JobError, Session};
use crate::keys::Key;
use crate::pose::{Handle, Poser, SolveParams};
use crate::project::KeyRef;

impl Session {
    /// The posed keys wanted now (their handles); solved poses no longer wanted are dropped.
    pub fn set_poses(&mut self, poses: &[(KeyRef, Vec<Handle>)]) {
        self.poses = poses.iter().cloned().collect();
        self.posed.retain(|r, _| self.poses.contains_key(r));
    }

    /// Adds posed keys to those wanted (an export's, beside the preview's), keeping the rest.
    pub fn add_poses(&mut self, poses: &[(KeyRef, Vec<Handle>)]) {
        self.poses.extend(poses.iter().cloned());
    }

    /// A wanted pose not solved yet (none before the model: a pose is solved on the manifold,
    /// and its segments say they wait for the model).
    pub fn unsolved_pose(&self) -> Option<KeyRef> {
        self.model.as_ref()?;
        self.poses.keys().filter(|r| !self.posed.contains_key(r)).min().copied()
    }

    /// [`Session::key`] with the pose's mean remaining handle error (0 for a plain frame).
    pub fn posed_key(&mut self, r: KeyRef) -> Result<(Key, f32), JobError> {
        let plain = self.frame_key(r.frame)?;
        if r.pose == 0 {
            return Ok((plain, 0.0));
        }
        if let Some(done) = self.posed.get(&r) {
            return done.clone().map_err(JobError::Pose);
        }
        let handles = self.poses.get(&r).ok_or(JobError::UnknownPose(r.frame))?;
        let solved = Poser::new(self.model("a posed key")?)
            .and_then(|poser| crate::keys::posed(&poser, &plain, handles, &SolveParams::default()))
            .map(|(key, solution)| (key, solution.mean_after()))
            .map_err(Arc::new);
        self.posed.insert(r, solved.clone());
        solved.map_err(JobError::Pose)
    }

    /// The key `r` shows at `(h, w)`, from its source frame cut at that size (`full`): the
    /// frame itself, or for a posed key the frame warped by the pose's field at that size
    /// ([`crate::pose::posed_frame_sized`]), with the pose's code.
    ///
    /// # Errors
    /// As [`Session::posed_key`]; decoder failures.
    pub fn key_at_size(&mut self, r: KeyRef, full: &Key, size: (usize, usize)) -> Result<Key, JobError> {
        if r.pose == 0 {
            return Ok(full.clone());
        }
        let posed = self.posed_key(r)?.0;
        let reference = self.frame_key(r.frame)?;
        let model = self.model("a posed key")?;
        let pixels = crate::pose::posed_frame_sized(model, &full.pixels, size, &reference.code, &posed.code)?;
        Ok(Key::new(pixels, posed.code))
    }
}
