//! The engine's world for one simulated grasp, in the TCP frame: the sinking table, the
//! object's convex pieces, the fixed hand with its palm boxes, and two fingers that slide
//! along the closing axis only (the set-up and its reasons are in the parent module's header).

use super::{PhysicsConfig, PhysicsError, PhysicsOutcome, PhysicsVerdict, RigidObject};
use crate::geometry::{Isometry3, Plane, UnitQuaternion, Vector3};
use crate::grasp::{Gripper, HandGeometry};
use nalgebra::Translation3;
use rapier3d_f64::prelude::*;

/// Half thickness of the table slab under the table plane, metres.
const TABLE_HALF_THICKNESS_M: f64 = 0.05;
/// Half size of the table slab along the plane, metres.
const TABLE_HALF_SIZE_M: f64 = 2.0;
/// Rapier's length unit: tolerances (allowed penetration 0.1 mm, contact prediction
/// 0.2 mm) are scaled for objects of centimetres rather than metres.
const LENGTH_UNIT: f64 = 0.1;
/// Time allowed after the fingers should have met, for a closing to end, seconds.
const CLOSING_SLACK_S: f64 = 0.5;
/// Stiffness of the jaws' coupling (per finger), N/m: 1 N along the closing axis moves the
/// pair 0.5 mm, and an explicit spring on a 0.1 kg finger is stable at 240 Hz far above it.
const JAW_COUPLING_N_M: f64 = 1000.0;
/// Damping of the jaws' coupling (per finger), N·s/m: about critical for the two fingers.
const JAW_COUPLING_DAMPING_N_S_M: f64 = 20.0;
/// A centre of mass more than this far from where it started in the hand has left it.
const DROPPED_SLIP_M: f64 = 0.05;

/// The parts of a scene that do not change between grasps.
pub(super) struct SceneShapes {
    pub(super) object: RigidObject,
    pieces: Vec<SharedShape>,
    table: Plane,
    world_from_table_slab: Isometry3,
}

impl SceneShapes {
    pub(super) fn new(object: RigidObject, table: &Plane) -> Result<Self, PhysicsError> {
        let pieces: Vec<SharedShape> = object
            .pieces
            .iter()
            .filter_map(|p| SharedShape::convex_hull(p))
            .collect();
        if pieces.is_empty() {
            return Err(PhysicsError::BadObject(
                "no convex piece has a volume (all degenerate)".into(),
            ));
        }
        let normal = table.normal.into_inner();
        let rotation =
            UnitQuaternion::rotation_between(&Vector3::z(), &normal).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        let centre = normal * (table.offset_m - TABLE_HALF_THICKNESS_M);
        Ok(SceneShapes {
            object,
            pieces,
            table: *table,
            world_from_table_slab: Isometry3::from_parts(Translation3::from(centre), rotation),
        })
    }
}

/// A finger's body, side (+1 for the +y finger) and colliders.
struct Finger {
    body: RigidBodyHandle,
    side: f64,
    colliders: Vec<ColliderHandle>,
}

struct World {
    pipeline: PhysicsPipeline,
    gravity: Vector3,
    params: IntegrationParameters,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    ccd: CCDSolver,
}

impl World {
    fn step(&mut self) {
        self.pipeline.step(
            &self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.joints,
            &mut self.multibody_joints,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// Whether the finger touches `object`, and its normal force on it along `axis`, N.
    fn finger_contact(
        &self,
        finger: &Finger,
        object: RigidBodyHandle,
        axis: &Vector3,
    ) -> (bool, f64) {
        let (touching, force_n, _) = self.finger_contact_points(finger, object, axis);
        (touching, force_n)
    }

    /// [`World::finger_contact`] and the number of contact points the solver uses.
    fn finger_contact_points(
        &self,
        finger: &Finger,
        object: RigidBodyHandle,
        axis: &Vector3,
    ) -> (bool, f64, usize) {
        let mut touching = false;
        let mut points = 0;
        let mut impulse = Vector3::zeros();
        for &c in &finger.colliders {
            for pair in self.narrow_phase.contact_pairs_with(c) {
                if !pair.has_any_active_contact {
                    continue;
                }
                let other = if pair.collider1 == c {
                    pair.collider2
                } else {
                    pair.collider1
                };
                if self.colliders.get(other).and_then(|o| o.parent()) == Some(object) {
                    touching = true;
                    impulse += pair.total_impulse();
                    points += pair
                        .manifolds
                        .iter()
                        .map(|m| m.data.solver_contacts.len())
                        .sum::<usize>();
                }
            }
        }
        // Rapier sums the contact impulse over its substeps and one stabilisation pass:
        // a force f held over the step reads f·dt·(n + 1)/n.
        let n = self.params.num_solver_iterations as f64;
        (
            touching,
            impulse.dot(axis).abs() / self.params.dt * n / (n + 1.0),
            points,
        )
    }
}

/// Smooth 0 → 1 with zero velocity and acceleration at both ends.
fn minimum_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Second derivative of [`minimum_jerk`].
fn minimum_jerk_acceleration(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * (60.0 - 180.0 * s + 120.0 * s * s)
}

/// The open hand's worst overlap with the table or the object, metres (positive = overlap),
/// and which.
fn start_overlap(
    scene: &SceneShapes,
    gripper: &Gripper,
    world_from_tcp: &Isometry3,
    opening_m: f64,
) -> (f64, &'static str) {
    let hand = HandGeometry::new(gripper);
    let table_depth = -hand.table_clearance_m(world_from_tcp, opening_m, &scene.table);
    let mut worst = (table_depth, "table");
    let identity = Isometry3::identity();
    for (tcp_from_box, cuboid) in hand.boxes_at(opening_m) {
        let world_from_box = world_from_tcp * tcp_from_box;
        for piece in &scene.pieces {
            if let Ok(Some(c)) = parry3d_f64::query::contact(
                &world_from_box,
                &cuboid,
                &identity,
                piece.as_ref(),
                0.0,
            ) {
                if -c.dist > worst.0 {
                    worst = (-c.dist, "object");
                }
            }
        }
    }
    worst
}

/// Runs one grasp trial (see the parent module's header).
pub(super) fn simulate(
    scene: &SceneShapes,
    gripper: &Gripper,
    config: &PhysicsConfig,
    friction: f64,
    world_from_tcp: &Isometry3,
    opening_m: f64,
) -> PhysicsVerdict {
    let mut verdict = PhysicsVerdict {
        outcome: PhysicsOutcome::Held,
        reason: String::new(),
        max_slip_m: 0.0,
        max_turn_rad: 0.0,
        squeeze_n: [0.0; 2],
        contact_points: [0; 2],
        turn_axis_tcp: [0.0; 3],
        simulated_s: 0.0,
        steps: 0,
    };
    let finish = |mut v: PhysicsVerdict, outcome: PhysicsOutcome, reason: String| {
        v.outcome = outcome;
        v.reason = reason;
        v
    };
    let pose_ok = world_from_tcp
        .translation
        .vector
        .iter()
        .all(|v| v.is_finite())
        && world_from_tcp.rotation.coords.iter().all(|v| v.is_finite());
    if !(pose_ok
        && opening_m.is_finite()
        && opening_m > 0.0
        && opening_m <= gripper.opening_max_m + 1e-9)
    {
        return finish(
            verdict,
            PhysicsOutcome::ClosesOnAir,
            format!(
                "no closing possible: opening {opening_m} m (hand opens 0–{:.3} m) or a non-finite pose",
                gripper.opening_max_m
            ),
        );
    }
    let (overlap_m, what) = start_overlap(scene, gripper, world_from_tcp, opening_m);
    if overlap_m > config.start_overlap_m {
        return finish(
            verdict,
            PhysicsOutcome::StartsInCollision,
            format!(
                "the open hand overlaps the {what} by {:.1} mm before closing",
                overlap_m * 1e3
            ),
        );
    }

    let object = &scene.object;
    // The whole trial runs in the TCP frame: the hand stays put, the table sinks by the
    // lift, and gravity grows by the lift's acceleration (a translating frame, so there is
    // no other inertial force). Each finger can then be a body that only slides along y.
    let tcp_from_world = world_from_tcp.inverse();
    let up = tcp_from_world.rotation * scene.table.normal.into_inner();
    let tcp_from_slab = tcp_from_world * scene.world_from_table_slab;
    let params = IntegrationParameters {
        dt: config.timestep_s,
        num_solver_iterations: config.solver_iterations,
        num_internal_pgs_iterations: config.pgs_iterations,
        length_unit: LENGTH_UNIT,
        friction_model: if config.simplified_friction {
            FrictionModel::Simplified
        } else {
            FrictionModel::Coulomb
        },
        contact_softness: SpringCoefficients {
            natural_frequency: config.contact_frequency_hz,
            ..SpringCoefficients::contact_defaults()
        },
        ..IntegrationParameters::default()
    };
    let mut w = World {
        pipeline: PhysicsPipeline::new(),
        gravity: -up * crate::eval::GRAVITY_M_S2,
        params,
        islands: IslandManager::new(),
        broad_phase: DefaultBroadPhase::new(),
        narrow_phase: NarrowPhase::new(),
        bodies: RigidBodySet::new(),
        colliders: ColliderSet::new(),
        joints: ImpulseJointSet::new(),
        multibody_joints: MultibodyJointSet::new(),
        ccd: CCDSolver::new(),
    };

    // Friction: pads and table use the Min rule, which wins over the object's Average, so
    // a pad–object contact has the pad's coefficient and the object–table one the table's.
    let object_friction = friction.max(config.table_friction);
    let table = w
        .bodies
        .insert(RigidBodyBuilder::kinematic_position_based().pose(tcp_from_slab));
    w.colliders.insert_with_parent(
        ColliderBuilder::cuboid(TABLE_HALF_SIZE_M, TABLE_HALF_SIZE_M, TABLE_HALF_THICKNESS_M)
            .friction(config.table_friction)
            .friction_combine_rule(CoefficientCombineRule::Min),
        table,
        &mut w.bodies,
    );
    // The object's colliders and mass properties are in world coordinates: its body's pose
    // is the TCP-from-world transform.
    let object_body = w.bodies.insert(
        RigidBodyBuilder::fixed()
            .pose(tcp_from_world)
            .additional_mass_properties(MassProperties::with_inertia_matrix(
                object.centre_of_mass,
                object.mass_kg,
                object.inertia_kg_m2,
            ))
            .can_sleep(false),
    );
    for piece in &scene.pieces {
        w.colliders.insert_with_parent(
            ColliderBuilder::new(piece.clone())
                .density(0.0)
                .friction(object_friction),
            object_body,
            &mut w.bodies,
        );
    }
    let hand = w.bodies.insert(RigidBodyBuilder::fixed());
    for b in &gripper.palm_boxes {
        let [hx, hy, hz] = b.half_extents_m;
        w.colliders.insert_with_parent(
            ColliderBuilder::cuboid(hx, hy, hz)
                .translation(b.centre())
                .friction(friction)
                .friction_combine_rule(CoefficientCombineRule::Min),
            hand,
            &mut w.bodies,
        );
    }
    let half_open = opening_m / 2.0;
    let mut fingers = Vec::new();
    for side in [1.0, -1.0] {
        // Only y is free: the finger's guide on the hand takes every other load.
        let body = w.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector3::new(0.0, side * half_open, 0.0))
                .lock_rotations()
                .enabled_translations(false, true, false)
                .gravity_scale(0.0)
                .can_sleep(false),
        );
        let mut colliders = Vec::new();
        for (k, b) in std::iter::once(&gripper.finger_box)
            .chain(&gripper.finger_links)
            .enumerate()
        {
            let [hx, hy, hz] = b.half_extents_m;
            let [cx, cy, cz] = b.centre_m;
            let builder = ColliderBuilder::cuboid(hx, hy, hz)
                .translation(Vector3::new(cx, side * cy, cz))
                .friction(friction)
                .friction_combine_rule(CoefficientCombineRule::Min);
            // The pad's box carries the finger's moving mass; the links ride along.
            let builder = if k == 0 {
                builder.mass(config.finger_mass_kg)
            } else {
                builder.density(0.0)
            };
            colliders.push(w.colliders.insert_with_parent(builder, body, &mut w.bodies));
        }
        fingers.push(Finger {
            body,
            side,
            colliders,
        });
    }
    let closing_axis = Vector3::y();
    let dt = config.timestep_s;
    // Until it touches, a finger moves at the closing speed; from its first touch on it is
    // pushed with the gripper's force, so the squeeze is exactly that force. Once the object
    // is released, the jaws are also coupled: the Panda's fingers ride one mechanism and move
    // symmetrically, so the midpoint between them is held (a stiff damped spring to where it
    // was at release) while the squeeze stays free. Without it, two independently pushed
    // fingers and the object between them float together along the closing axis, and any
    // small load along it carries them away.
    let mut pushing = [false; 2];
    let jaw_midpoint = |w: &World| -> (f64, f64) {
        let (mut y, mut v) = (0.0, 0.0);
        for f in &fingers {
            if let Some(b) = w.bodies.get(f.body) {
                y += b.translation().y / 2.0;
                v += b.linvel().y / 2.0;
            }
        }
        (y, v)
    };
    let drive = |w: &mut World, pushing: &[bool; 2], centre_y_m: Option<f64>| {
        let centring_n = centre_y_m.map_or(0.0, |c| {
            let (y, v) = jaw_midpoint(w);
            -JAW_COUPLING_N_M * (y - c) - JAW_COUPLING_DAMPING_N_S_M * v
        });
        for (f, &push) in fingers.iter().zip(pushing) {
            if let Some(b) = w.bodies.get_mut(f.body) {
                b.reset_forces(true);
                if push {
                    b.add_force(
                        Vector3::y() * (centring_n - f.side * gripper.max_force_n),
                        true,
                    );
                } else {
                    b.set_linvel(-Vector3::y() * (f.side * config.closing_speed_m_s), true);
                }
            }
        }
    };

    // Close: until both fingers touch and have squeezed for the settling time.
    let close_budget_s = half_open / config.closing_speed_m_s + CLOSING_SLACK_S;
    let mut both_since: Option<f64> = None;
    let mut t = 0.0;
    loop {
        drive(&mut w, &pushing, None);
        w.step();
        verdict.steps += 1;
        t += dt;
        let touch: Vec<(bool, f64)> = fingers
            .iter()
            .map(|f| w.finger_contact(f, object_body, &closing_axis))
            .collect();
        for (p, (on, _)) in pushing.iter_mut().zip(&touch) {
            *p |= *on;
        }
        let crossed = fingers.iter().any(|f| {
            w.bodies
                .get(f.body)
                .is_some_and(|b| b.translation().y * f.side < 0.0)
        });
        if touch.iter().all(|(on, _)| *on) {
            let since = *both_since.get_or_insert(t);
            if t - since >= config.settle_s {
                verdict.squeeze_n = [touch[0].1, touch[1].1];
                for (k, f) in fingers.iter().enumerate() {
                    verdict.contact_points[k] =
                        w.finger_contact_points(f, object_body, &closing_axis).2;
                }
                break;
            }
        } else {
            both_since = None;
        }
        if crossed || t > close_budget_s + config.settle_s {
            verdict.simulated_s = t;
            let names: Vec<&str> = touch
                .iter()
                .zip(["+y", "−y"])
                .filter(|((on, _), _)| !on)
                .map(|(_, n)| n)
                .collect();
            return finish(
                verdict,
                PhysicsOutcome::ClosesOnAir,
                format!(
                    "the {} finger closed {:.1} mm without touching the object",
                    names.join(" and "),
                    half_open * 1e3
                ),
            );
        }
    }

    // Release the object and lift.
    if let Some(b) = w.bodies.get_mut(object_body) {
        b.set_body_type(RigidBodyType::Dynamic, true);
    }
    let pose_of = |w: &World, h: RigidBodyHandle| w.bodies.get(h).map(|b| *b.position());
    let Some(object0) = pose_of(&w, object_body) else {
        return finish(verdict, PhysicsOutcome::Unstable, "a body vanished".into());
    };
    // Slip is measured where the hand holds: the object's point that started at the TCP,
    // midway between the pads (the centre of mass would mix in the turn, times its lever).
    let held_point_in_object = object0.inverse() * nalgebra::Point3::origin();
    // Slip is relative to the pads: the jaws' common motion along the closing axis (the
    // coupling's give) moves the object with them and is not slip.
    let jaws0_y_m = jaw_midpoint(&w).0;
    let lift_steps = (config.lift_s / dt).ceil() as usize;
    let hold_steps = (config.hold_s / dt).ceil() as usize;
    for k in 1..=lift_steps + hold_steps {
        let s = k as f64 / lift_steps as f64;
        let sink = config.lift_m * minimum_jerk(s);
        let lift_acceleration = if s <= 1.0 {
            config.lift_m * minimum_jerk_acceleration(s) / (config.lift_s * config.lift_s)
        } else {
            0.0
        };
        w.gravity = -up * (crate::eval::GRAVITY_M_S2 + lift_acceleration);
        if let Some(b) = w.bodies.get_mut(table) {
            b.set_next_kinematic_position(Isometry3::from_parts(
                Translation3::from(tcp_from_slab.translation.vector - up * sink),
                tcp_from_slab.rotation,
            ));
        }
        drive(&mut w, &[true, true], Some(jaws0_y_m));
        w.step();
        verdict.steps += 1;
        t += dt;
        let Some(object_now) = pose_of(&w, object_body) else {
            return finish(verdict, PhysicsOutcome::Unstable, "a body vanished".into());
        };
        let jaws_shift = Vector3::y() * (jaw_midpoint(&w).0 - jaws0_y_m);
        let slip_m = ((object_now * held_point_in_object).coords - jaws_shift).norm();
        let turn = object_now.rotation * object0.rotation.inverse();
        let turn_rad = turn.angle();
        if let Some(axis) = turn.axis() {
            verdict.turn_axis_tcp = axis.into_inner().into();
        }
        verdict.simulated_s = t;
        if !(slip_m.is_finite() && turn_rad.is_finite()) {
            return finish(
                verdict,
                PhysicsOutcome::Unstable,
                "non-finite object pose".into(),
            );
        }
        verdict.max_slip_m = verdict.max_slip_m.max(slip_m);
        verdict.max_turn_rad = verdict.max_turn_rad.max(turn_rad);
        if slip_m > config.max_slip_m || turn_rad > config.max_turn_rad {
            let phase = if k <= lift_steps {
                "lifting"
            } else {
                "holding"
            };
            let since_release_s = k as f64 * dt;
            let touched = fingers
                .iter()
                .any(|f| w.finger_contact(f, object_body, &closing_axis).0);
            let [ax, ay, az] = verdict.turn_axis_tcp;
            let numbers = format!(
                "{:.1} mm and {:.1}° (about TCP [{ax:.2}, {ay:.2}, {az:.2}]) after {since_release_s:.2} s ({phase}); squeeze {:.0} / {:.0} N on {} / {} contact points",
                slip_m * 1e3,
                turn_rad.to_degrees(),
                verdict.squeeze_n[0],
                verdict.squeeze_n[1],
                verdict.contact_points[0],
                verdict.contact_points[1]
            );
            let (outcome, what) = if !touched || slip_m > DROPPED_SLIP_M {
                (PhysicsOutcome::Dropped, "the object left the hand")
            } else if turn_rad > config.max_turn_rad {
                (PhysicsOutcome::Turns, "the object turned in the hand")
            } else {
                (PhysicsOutcome::Slips, "the object slid in the hand")
            };
            return finish(verdict, outcome, format!("{what}: {numbers}"));
        }
    }
    let reason = format!(
        "held: lifted {:.0} mm and held {:.1} s; worst slip {:.1} mm, turn {:.1}°; squeeze {:.0} / {:.0} N",
        config.lift_m * 1e3,
        config.hold_s,
        verdict.max_slip_m * 1e3,
        verdict.max_turn_rad.to_degrees(),
        verdict.squeeze_n[0],
        verdict.squeeze_n[1]
    );
    finish(verdict, PhysicsOutcome::Held, reason)
}
