//! Wire ↔ core conversions. Decoding validates everything a client controls (buffer sizes,
//! intrinsics, poses, keypoints, limits) before any core code sees it, so the core gets
//! only well-formed values and a bad frame becomes INVALID_ARGUMENT, never a panic.
//! Requests decode into the service's own types (`api.rs`), which is all `App` takes.

use super::api::{
    self, ClientId, ClosedSession, OpenSession, OutcomeReport, PlanGrasps, PlannedGrasps,
    SessionLimits,
};
use super::errors::ServiceError;
use super::models::ModelRow;
use super::proto::v1 as pb;
use crate::geometry::{pose_from_parts, pose_to_parts, Isometry3, Plane, Point3, Vector3};
use crate::pipeline::{FrameSegmentation, IntegrateReport};

mod frame;

pub use frame::{check_frame_size, frame_from_pb, frame_to_pb, observation_from_pb};

fn invalid(message: impl Into<String>) -> ServiceError {
    ServiceError::InvalidArgument(message.into())
}

/// A vector whose components must all be finite.
pub fn vector_from_pb(v: &pb::Vector3, what: &str) -> Result<Vector3, ServiceError> {
    let out = Vector3::new(v.x, v.y, v.z);
    if out.iter().all(|c| c.is_finite()) {
        Ok(out)
    } else {
        Err(invalid(format!("{what} has a non-finite component")))
    }
}

/// Wire vector of a core vector.
pub fn vector_to_pb(v: &Vector3) -> pb::Vector3 {
    pb::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// Wire vector of a core point.
pub fn point_to_pb(p: &Point3) -> pb::Vector3 {
    vector_to_pb(&p.coords)
}

/// A pose; missing parts, NaN and non-unit quaternions are rejected, naming `what`.
pub fn pose_from_pb(pose: Option<&pb::Pose>, what: &str) -> Result<Isometry3, ServiceError> {
    let pose = pose.ok_or_else(|| invalid(format!("{what} is missing")))?;
    let t = pose
        .translation
        .as_ref()
        .ok_or_else(|| invalid(format!("{what}.translation is missing")))?;
    let q = pose
        .rotation
        .as_ref()
        .ok_or_else(|| invalid(format!("{what}.rotation is missing")))?;
    pose_from_parts([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
        .map_err(|err| invalid(format!("{what}: {err}")))
}

/// Wire pose of a core pose.
pub fn pose_to_pb(pose: &Isometry3) -> pb::Pose {
    let (t, q) = pose_to_parts(pose);
    pb::Pose {
        translation: Some(pb::Vector3 {
            x: t[0],
            y: t[1],
            z: t[2],
        }),
        rotation: Some(pb::Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    }
}

/// A plane on the wire.
pub fn plane_to_pb(plane: &Plane) -> pb::Plane {
    pb::Plane {
        normal: Some(vector_to_pb(&plane.normal.into_inner())),
        offset_m: plane.offset_m,
    }
}

/// A table plane; `None` on the wire means the default table z = 0.
pub fn plane_from_pb(plane: Option<&pb::Plane>) -> Result<Plane, ServiceError> {
    let Some(plane) = plane else {
        return Ok(Plane::table_z0());
    };
    let normal = plane
        .normal
        .as_ref()
        .ok_or_else(|| invalid("table.normal is missing"))?;
    let normal = vector_from_pb(normal, "table.normal")?;
    Plane::new(normal, plane.offset_m)
        .ok_or_else(|| invalid("table plane needs a non-zero normal and a finite offset"))
}

/// `OpenSessionRequest` → [`OpenSession`] of `client`.
pub fn open_session_from_pb(
    req: &pb::OpenSessionRequest,
    client: ClientId,
) -> Result<OpenSession, ServiceError> {
    api::check_len("object_class", &req.object_class, api::MAX_NAME_LEN)?;
    api::check_len("gripper", &req.gripper, api::MAX_NAME_LEN)?;
    let voxel = req.voxel_size_m;
    if !(voxel == 0.0 || (voxel.is_finite() && voxel > 0.0)) {
        return Err(invalid(format!(
            "voxel_size_m must be positive (or 0 for the default), got {voxel}"
        )));
    }
    Ok(OpenSession {
        object_class: req.object_class.clone(),
        table: plane_from_pb(req.table.as_ref())?,
        table_given: req.table.is_some(),
        world_from_base: match &req.world_from_base {
            Some(pose) => Some(pose_from_pb(Some(pose), "world_from_base")?),
            None => None,
        },
        voxel_size_m: (voxel > 0.0).then_some(voxel),
        gripper: (!req.gripper.is_empty()).then(|| req.gripper.clone()),
        client,
    })
}

/// Wire limits.
pub fn limits_to_pb(limits: &SessionLimits) -> pb::SessionLimits {
    pb::SessionLimits {
        max_frames: limits.max_frames,
        max_frame_pixels: limits.max_frame_pixels,
        max_memory_bytes: limits.max_memory_bytes,
        idle_ttl_s: limits.idle_ttl_s,
    }
}

/// What segmentation did with a frame that came without a mask.
pub fn segmentation_to_pb(s: &FrameSegmentation) -> pb::SegmentationReport {
    pb::SegmentationReport {
        frame_index: s.frame_index,
        cluster: s.cluster as u32,
        cluster_count: s.cluster_count as u32,
        pixel_count: s.pixel_count as u64,
        reason: s.reason.clone(),
        table: Some(pb::TablePlaneFit {
            plane: Some(plane_to_pb(&s.table)),
            rms_m: s.table_rms_m,
            adopted: s.table_adopted,
        }),
    }
}

/// Adds one fused frame's report to a stream's summary.
pub fn add_integrate_report(summary: &mut pb::StreamFramesResponse, report: &IntegrateReport) {
    summary.frames_accepted += 1;
    summary.frames_total = report.frames_total;
    summary.pixels_used += report.pixels_used;
    summary.pixels_dropped += report.pixels_dropped;
    summary.blocks_allocated += report.blocks_allocated;
    summary.block_count = report.block_count;
    summary.memory_bytes = report.memory_bytes;
}

/// `PlanGraspRequest` → [`PlanGrasps`].
pub fn plan_request_from_pb(req: &pb::PlanGraspRequest) -> Result<PlanGrasps, ServiceError> {
    api::check_len("session_id", &req.session_id, api::MAX_ID_LEN)?;
    api::check_len("task", &req.task, api::MAX_NAME_LEN)?;
    Ok(PlanGrasps {
        session_id: req.session_id.clone(),
        task: req.task.clone(),
        baseline: plan_mode_from_pb(req.mode)? == PlanMode::Baseline,
        max_grasps: (req.max_grasps > 0).then_some(req.max_grasps),
        seed: req.seed,
        weights: req.weights.as_ref().map(|w| [w.w1, w.w2, w.w3]),
        tasks: req.tasks.clone(),
    })
}

/// [`PlannedGrasps`] → `PlanGraspResponse`.
pub fn plan_response_to_pb(planned: &PlannedGrasps) -> pb::PlanGraspResponse {
    let report = &planned.report;
    let mut response = pb::PlanGraspResponse {
        plan_id: planned.plan_id.clone(),
        grasps: report
            .output
            .grasps
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let mut grasp = grasp_to_pb(i + 1, g);
                grasp.task_factors = factors_to_pb(planned.task_factors.get(i));
                if let Some(s) = planned.success.get(i) {
                    grasp.success_probability = s.probability;
                    grasp.calibration = Some(provenance_to_pb(s));
                }
                grasp
            })
            .collect(),
        keypoints: report
            .keypoints
            .iter()
            .map(|(name, p)| pb::Keypoint3d {
                name: name.clone(),
                position: Some(point_to_pb(p)),
            })
            .collect(),
        missing_keypoints: planned.missing_keypoints.clone(),
        model_id: planned.model_id.clone(),
        model_version: planned.model_version,
        timings_ms: report
            .timings
            .stages()
            .into_iter()
            .map(|(stage, ms)| (stage.to_string(), ms))
            .collect(),
        dropped: report
            .dropped
            .iter()
            .map(|(reason, n)| (reason.key().to_string(), *n as u64))
            .collect(),
        tasks: planned.tasks.clone(),
        conflict: planned.conflict.as_ref().map(|c| pb::TaskConflict {
            task_a: c.task_a.clone(),
            task_b: c.task_b.clone(),
            best_joint_t: c.best_joint_t,
            proven: c.proven,
            message: c.message(crate::grasp::PlannerConfig::default().p3_floor),
        }),
        ..refusal_fields(&report.output)
    };
    if let Some(grasp) = response.not_task_suitable.as_mut() {
        grasp.task_factors = factors_to_pb(Some(&planned.not_task_suitable_factors));
        // Its probability is of holding only (outcome "held"): it does not suit the task.
        if let Some(s) = &planned.not_task_suitable_success {
            grasp.success_probability = s.probability;
            grasp.calibration = Some(provenance_to_pb(s));
        }
    }
    response
}

/// A calibrated probability's provenance on the wire (a sequence's parts nested).
pub fn provenance_to_pb(s: &crate::outcomes::SuccessEstimate) -> pb::CalibrationProvenance {
    pb::CalibrationProvenance {
        key: s.key.clone(),
        method: s.method.to_string(),
        sim_samples: s.sim_samples,
        reported_samples: s.reported_samples,
        model_version: s.model_version,
        outcome: s.event.key().to_string(),
        calibrated_score: s.score,
        parts: s.parts.iter().map(provenance_to_pb).collect(),
        probability: s.probability,
    }
}

fn factors_to_pb(factors: Option<&Vec<crate::task_model::TaskFactor>>) -> Vec<pb::TaskFactor> {
    factors
        .into_iter()
        .flatten()
        .map(|f| pb::TaskFactor {
            task: f.task.clone(),
            factor: f.factor,
        })
        .collect()
}

/// `ReportOutcomeRequest` → [`OutcomeReport`].
pub fn outcome_from_pb(req: &pb::ReportOutcomeRequest) -> OutcomeReport {
    OutcomeReport {
        session_id: req.session_id.clone(),
        plan_id: req.plan_id.clone(),
        grasp_rank: req.grasp_rank,
        held: req.held,
        task_met: req.task_met,
        note: req.note.clone(),
        synthetic: req.synthetic,
        propose_exemplar: req.propose_exemplar,
    }
}

/// [`ClosedSession`] → `CloseSessionResponse`.
pub fn closed_to_pb(closed: &ClosedSession) -> pb::CloseSessionResponse {
    pb::CloseSessionResponse {
        frames_fused: closed.frames_fused,
        plans: closed.plans,
        outcomes: closed.outcomes,
    }
}

/// A model row as the wire's `ModelInfo`.
pub fn model_info_to_pb(row: &ModelRow) -> pb::ModelInfo {
    pb::ModelInfo {
        object_class: row.class.clone(),
        task: row.task.clone(),
        model_id: row.model_id.clone(),
        version: row.version,
        exemplar_count: row.exemplar_ids.len() as u32,
    }
}

/// How a plan is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanMode {
    /// P1 + P2 + P3 with sampling by the task model.
    TaskModel,
    /// The paper's baseline: P1 and P2, uniform sampling.
    Baseline,
}

/// The wire enum; unknown values are rejected (an old server must not silently plan
/// something else than a newer client asked for).
pub fn plan_mode_from_pb(mode: i32) -> Result<PlanMode, ServiceError> {
    match pb::PlanMode::try_from(mode) {
        Ok(pb::PlanMode::Unspecified | pb::PlanMode::TaskModel) => Ok(PlanMode::TaskModel),
        Ok(pb::PlanMode::Baseline) => Ok(PlanMode::Baseline),
        Err(_) => Err(invalid(format!("unknown plan mode {mode}"))),
    }
}

/// Wire grasp of a planner grasp, ranked from 1.
pub fn grasp_to_pb(rank: usize, grasp: &crate::grasp::Grasp) -> pb::Grasp {
    pb::Grasp {
        rank: rank as u32,
        world_from_tcp: Some(pose_to_pb(&grasp.world_from_tcp)),
        width_m: grasp.width_m,
        contacts: grasp
            .contacts
            .iter()
            .map(|c| pb::Contact {
                point: Some(point_to_pb(&c.point)),
                normal: Some(vector_to_pb(&c.normal)),
            })
            .collect(),
        score: Some(pb::Score {
            total: grasp.score.total,
            p1: grasp.score.p1,
            p2: grasp.score.p2,
            p3: grasp.score.p3,
            p4: grasp.score.p4,
        }),
        joints_rad: grasp.joints.to_vec(),
        success_probability: 0.0,
        calibration: None,
        task_factors: Vec::new(),
    }
}

/// The refusal fields of a plan's response (`found`, `refusal`, `not_task_suitable`), the
/// rest left default for the caller's struct update.
pub fn refusal_fields(output: &crate::grasp::PlanOutput) -> pb::PlanGraspResponse {
    pb::PlanGraspResponse {
        found: !output.grasps.is_empty(),
        refusal: output.refusal.as_ref().map(|r| pb::Refusal {
            reason: r.reason.key().to_string(),
            message: r.message.clone(),
        }),
        not_task_suitable: output.not_task_suitable.as_ref().map(|g| grasp_to_pb(0, g)),
        ..Default::default()
    }
}

#[cfg(test)]
mod calibration_tests;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{DepthImage, Frame, Intrinsics, Keypoint2d, Mask};
    use std::collections::BTreeMap;

    fn small_frame() -> Frame {
        let intrinsics = Intrinsics {
            width: 4,
            height: 3,
            fx: 100.0,
            fy: 100.0,
            cx: 1.5,
            cy: 1.0,
        };
        Frame {
            intrinsics,
            depth: DepthImage::from_f32_m(4, 3, vec![0.5; 12]).unwrap(),
            mask: Some(Mask::new(4, 3, (0..12).map(|i| i % 2 == 0).collect()).unwrap()),
            color: None,
            world_from_camera: pose_from_parts([0.1, 0.2, 0.6], [1.0, 0.0, 0.0, 0.0]).unwrap(),
            keypoints_2d: vec![Keypoint2d {
                name: "top".into(),
                u: 1.0,
                v: 2.0,
                confidence: 0.9,
            }],
        }
    }

    #[test]
    fn round_trips_a_frame_in_both_depth_encodings() {
        let frame = small_frame();
        for u16_mm in [false, true] {
            let (back, kp3) =
                frame_from_pb(&frame_to_pb(&frame, &BTreeMap::new(), u16_mm)).unwrap();
            assert!(kp3.is_empty());
            assert_eq!(back.mask, frame.mask);
            assert_eq!(back.keypoints_2d, frame.keypoints_2d);
            assert!((back.depth.depth_m[5] - 0.5).abs() < 1e-6);
            assert!((back.world_from_camera.translation.vector.z - 0.6).abs() < 1e-12);
        }
    }

    #[test]
    fn rejects_wrong_buffers_intrinsics_and_poses() {
        let frame = small_frame();
        let mut wire = frame_to_pb(&frame, &BTreeMap::new(), false);
        if let Some(pb::depth_image::Encoding::F32LeM(bytes)) =
            wire.depth.as_mut().and_then(|d| d.encoding.as_mut())
        {
            bytes.truncate(40);
        }
        let err = frame_from_pb(&wire).unwrap_err();
        assert!(
            matches!(err, ServiceError::InvalidArgument(ref m) if m.contains("10 values")),
            "{err}"
        );

        let mut wire = frame_to_pb(&frame, &BTreeMap::new(), false);
        wire.intrinsics.as_mut().unwrap().fx = -1.0;
        assert!(matches!(
            frame_from_pb(&wire),
            Err(ServiceError::InvalidArgument(_))
        ));

        let mut wire = frame_to_pb(&frame, &BTreeMap::new(), false);
        wire.world_from_camera
            .as_mut()
            .unwrap()
            .translation
            .as_mut()
            .unwrap()
            .y = f64::NAN;
        let err = frame_from_pb(&wire).unwrap_err();
        assert!(err.to_string().contains("non-finite"), "{err}");

        // Finite but absurd given keypoints are the client's fault, not a scoring failure.
        let mut far = BTreeMap::new();
        far.insert("top".to_string(), Point3::new(1e308, 0.0, 0.0));
        let err = frame_from_pb(&frame_to_pb(&frame, &far, false)).unwrap_err();
        assert!(
            matches!(err, ServiceError::InvalidArgument(ref m) if m.contains("from the world origin")),
            "{err}"
        );

        let wire = frame_to_pb(&frame, &BTreeMap::new(), false);
        assert!(matches!(
            check_frame_size(&wire, 11),
            Err(ServiceError::ResourceExhausted(_))
        ));
        assert!(check_frame_size(&wire, 12).is_ok());
    }
}
