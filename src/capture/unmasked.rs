//! Frames recorded without a mask: segmented from their depth (`crate::segment`) before
//! fusion, so that the table and the rest of the scene are not fused into the object.

use super::Capture;
use crate::segment::{segment_frame, SegmentConfig, SegmentError, Segmentation};

impl Capture {
    /// Gives every frame without a mask the mask of its segmented object, and, when the
    /// capture has no `table`, takes the plane fitted to the first such frame as the table.
    /// Returns each segmented frame's index and segmentation; an error names the frame.
    pub fn segment_unmasked(
        &mut self,
        config: &SegmentConfig,
    ) -> Result<Vec<(usize, Segmentation)>, (usize, SegmentError)> {
        let mut done = Vec::new();
        for (i, frame) in self.frames.iter_mut().enumerate() {
            if frame.mask.is_some() {
                continue;
            }
            let s = segment_frame(frame, config).map_err(|e| (i, e))?;
            frame.mask = Some(s.mask.clone());
            if self.table.is_none() {
                self.table = Some(s.table);
            }
            done.push((i, s));
        }
        Ok(done)
    }
}
