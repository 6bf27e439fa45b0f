//! Trimming a clip to a frame range (the studio's trim edit).

use super::{Clip, FrameFiles, GroundTruth, HumanArrays, MaskArrays, NamedArray, SceneArrays};

/// Why a frame range cannot be cut out of a clip.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TrimError {
    /// `start >= end`: no frame would be left.
    #[error("trim [{start}, {end}) is empty: the start must be below the end")]
    Empty { start: usize, end: usize },
    /// The range reaches past the clip's last frame.
    #[error(
        "trim [{start}, {end}) is out of range: the clip has {frames} frames (end at most {frames})"
    )]
    OutOfRange {
        start: usize,
        end: usize,
        frames: usize,
    },
}

/// Checks `[start, end)` against a clip of `frames` frames.
pub fn check_trim(range: [usize; 2], frames: usize) -> Result<(), TrimError> {
    let [start, end] = range;
    if start >= end {
        return Err(TrimError::Empty { start, end });
    }
    if end > frames {
        return Err(TrimError::OutOfRange { start, end, frames });
    }
    Ok(())
}

/// The frames `order` (input frame indices, in output order) of a frame-major flat array
/// of `per_frame` values a frame; frames past the array's end are left out.
fn frames_of<T: Clone>(v: &[T], per_frame: usize, order: &[usize]) -> Vec<T> {
    let mut out = Vec::with_capacity(order.len() * per_frame);
    for &t in order {
        if let Some(f) = v.get(t * per_frame..(t + 1) * per_frame) {
            out.extend_from_slice(f);
        }
    }
    out
}

/// Frame indices that play a clip of `frames` frames forward, then backward, then forward
/// again, … until `total` frames: a long clip without a jump at any seam (for tests of
/// long clips' time and memory). `frames` must be at least 1.
pub fn ping_pong_order(frames: usize, total: usize) -> Vec<usize> {
    let period = (2 * frames).saturating_sub(2).max(1);
    (0..total)
        .map(|i| {
            let k = i % period;
            if k < frames { k } else { period - k }
        })
        .collect()
}

impl Clip {
    /// The clip cut to frames `[start, end)`: every per-frame array (depth, confidence,
    /// cameras, masks, vertices, joints, keypoints, translations, per-frame SMPL-X
    /// parameters, ground-truth joints, frame files) keeps only those frames; what is
    /// not per frame (intrinsics, faces, vertex parts, the ground-truth scene and its
    /// transform) is kept as is. The π³ world stays the first *original* camera's.
    pub fn trimmed(&self, range: [usize; 2]) -> Result<Clip, TrimError> {
        check_trim(range, self.meta.frames)?;
        let order: Vec<usize> = (range[0]..range[1]).collect();
        Ok(self.reordered(&order))
    }

    /// The clip with frames `order` (indices into this clip's frames, each below its
    /// frame count, in the new order; repeats allowed): per-frame arrays as in
    /// [`Clip::trimmed`], the rest kept as is.
    pub fn reordered(&self, order: &[usize]) -> Clip {
        let frames = self.meta.frames;
        let order: Vec<usize> = order.iter().copied().filter(|&t| t < frames).collect();
        let range = order.as_slice();
        let px = self.meta.depth_pixels();
        let nv = self.human.num_vertices;
        let nj = self.meta.joint_names.len();
        let per = |len: usize| len.checked_div(frames).unwrap_or(0);
        let mut meta = self.meta.clone();
        meta.frames = order.len();
        let scene = SceneArrays {
            depth: frames_of(&self.scene.depth, px, range),
            conf: self.scene.conf.as_ref().map(|c| frames_of(c, px, range)),
            world_from_camera: frames_of(&self.scene.world_from_camera, 1, range),
            intrinsics: self.scene.intrinsics,
        };
        let masks = MaskArrays {
            person: frames_of(&self.masks.person, px, range),
        };
        let smplx_params = self
            .human
            .smplx_params
            .iter()
            .map(|p| {
                // Per-frame parameters have T leading rows; the others (e.g. betas [10])
                // pass through.
                if p.shape.len() >= 2 && p.shape[0] == frames {
                    let row: usize = p.shape[1..].iter().product();
                    let mut shape = p.shape.clone();
                    shape[0] = meta.frames;
                    NamedArray {
                        name: p.name.clone(),
                        shape,
                        data: frames_of(&p.data, row, range),
                    }
                } else {
                    p.clone()
                }
            })
            .collect();
        let human = HumanArrays {
            num_vertices: nv,
            vertices: frames_of(&self.human.vertices, nv * 3, range),
            faces: self.human.faces.clone(),
            joints: frames_of(&self.human.joints, nj * 3, range),
            keypoints_2d: frames_of(
                &self.human.keypoints_2d,
                per(self.human.keypoints_2d.len()),
                range,
            ),
            transl: frames_of(&self.human.transl, 1, range),
            vertex_part: self.human.vertex_part.clone(),
            smplx_params,
        };
        let ground_truth = self.ground_truth.as_ref().map(|g| GroundTruth {
            joints_world: frames_of(&g.joints_world, nj * 3, range),
            scene_points: g.scene_points.clone(),
            scale: g.scale,
            world_from_pi3: g.world_from_pi3,
        });
        let frame_files = self.frames.as_ref().map(|f| FrameFiles {
            paths: frames_of(&f.paths, 1, range),
        });
        Clip {
            meta,
            scene,
            masks,
            human,
            ground_truth,
            frames: frame_files,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ping_pong_order;

    #[test]
    fn ping_pong_plays_forward_then_back_without_repeating_the_turn() {
        assert_eq!(ping_pong_order(3, 9), [0, 1, 2, 1, 0, 1, 2, 1, 0]);
        assert_eq!(ping_pong_order(1, 3), [0, 0, 0]);
        assert_eq!(ping_pong_order(2, 5), [0, 1, 0, 1, 0]);
        let o = ping_pong_order(251, 10_000);
        assert!(o.windows(2).all(|w| w[0].abs_diff(w[1]) == 1));
    }
}
