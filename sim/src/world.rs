//! The simulated hexapod: rapier3d multibody legs with force-based position servos, on a
//! terrain, stepped at the controller's 10 ms tick. Settings from shared/notes/rapier3d.md:
//! multibody joints (impulse-joint motors are too soft for 30 g links), ForceBased motors,
//! 1 substep with 4 solver sweeps, every link awake, `enhanced-determinism`.
//!
//! One [`Sim::step`] is: apply joint targets (after fault overrides) → physics step Δt →
//! re-centre the terrain patch if the robot neared its edge. The pipeline's steps are in
//! that one function; all state is in plain sets addressed by handles.

use crate::effort::LinkVelocity;
use crate::terrain::Terrain;
use hal::robot::RobotFile;
use rapier3d::prelude::*;

/// The controller's tick, s.
pub const DT: f64 = 0.01;

pub use hal::servo::JointState;

/// Ground truth of the body in the world frame (z up): position of the body's centre,
/// rotation (quaternion x, y, z, w), velocities, and velocities in the body frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyState {
    /// Position of the body's centre, m, world frame.
    pub position: [f64; 3],
    /// Rotation, quaternion (x, y, z, w).
    pub rotation: [f64; 4],
    /// Velocity, m/s, world frame.
    pub linvel: [f64; 3],
    /// Angular velocity, rad/s, world frame.
    pub angvel: [f64; 3],
    /// Velocity in the body frame: forward, left, up (m/s).
    pub body_linvel: [f64; 3],
    /// Angular velocity in the body frame: roll, pitch, yaw rates (rad/s).
    pub body_angvel: [f64; 3],
    /// Heading (rad, counter-clockwise from world x) and tilt from upright (rad).
    pub heading: f64,
    /// Tilt from upright, rad.
    pub tilt: f64,
}

/// One joint: its child link, the multibody joint, its axis in the parent's frame.
#[derive(Clone, Debug)]
struct JointLink {
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    handle: MultibodyJointHandle,
    /// Joint frame in parent and child local coordinates (X is the axis).
    frame1: Pose,
    frame2: Pose,
}

/// Servo law actually in force on a joint this tick (after faults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ServoLaw {
    pub target: f64,
    pub kp: f64,
    pub kd: f64,
    pub max_torque: f64,
}

/// The simulated hexapod: a rapier3d multibody on a terrain, its servos and faults; stepped Δt = 10 ms at a time.
pub struct Sim {
    robot: RobotFile,
    terrain: Terrain,
    gravity: Vector,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    body: RigidBodyHandle,
    joints: Vec<JointLink>,
    feet: Vec<ColliderHandle>,
    ground: ColliderHandle,
    /// Centre of the heightfield patch, in grid cells (None for flat ground).
    patch_centre: Option<(i64, i64)>,
    /// The torque each servo applied during the last step (crate::effort).
    efforts: Vec<f64>,
    /// Scratch: link velocities before the step.
    before: Vec<LinkVelocity>,
    /// The targets the servos held during the last step, after fault overrides.
    applied: Vec<f64>,
    /// Bit n: joint n's torque off (limp).
    torque_off: u32,
    /// Per joint, a torque limit below the servo's (infinity: none).
    torque_limit: Vec<f64>,
    tick: u64,
}

/// Half the side of the heightfield patch (m), and how far the robot may stray from its centre
/// before it is rebuilt around it.
const PATCH_HALF: f64 = 4.0;
const RECENTRE_AT: f64 = 2.0;
const ROBOT: Group = Group::GROUP_1;
const GROUND: Group = Group::GROUP_2;

impl Sim {
    /// A robot standing at the origin facing +x, settled for 1 s under its standing pose (the
    /// clock starts after that).
    pub fn new(robot: &RobotFile, terrain: Terrain) -> Self {
        let params = IntegrationParameters {
            dt: DT as Real,
            num_solver_iterations: 1,
            num_internal_pgs_iterations: 4,
            ..IntegrationParameters::default()
        };
        let mut sim = Sim {
            robot: robot.clone(),
            terrain,
            gravity: Vector::new(0.0, 0.0, -9.81),
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            body: RigidBodyHandle::invalid(),
            joints: Vec::new(),
            feet: Vec::new(),
            ground: ColliderHandle::invalid(),
            patch_centre: None,
            efforts: Vec::new(),
            before: Vec::new(),
            applied: Vec::new(),
            torque_off: 0,
            torque_limit: vec![f64::INFINITY; robot.joint_count()],
            tick: 0,
        };
        let ground_z = sim.highest_ground_near_origin();
        sim.build_ground((0.0, 0.0));
        sim.build_robot(ground_z);
        let stand = robot.standing_pose();
        for _ in 0..100 {
            sim.physics_step(&stand);
        }
        sim.tick = 0;
        sim
    }

    /// The robot it was built from.
    pub fn robot(&self) -> &RobotFile {
        &self.robot
    }

    /// The ground.
    pub fn terrain(&self) -> Terrain {
        self.terrain
    }

    /// Ticks stepped since the start.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.tick as f64 * DT
    }

    /// The servo-side faults from this step on: joints whose bit is set in `torque_off` have
    /// no stiffness and a little damping (a limp leg); `torque_limit[n]` caps joint n's torque
    /// below the servo's (infinity: no cap).
    pub fn set_servo_faults(&mut self, torque_off: u32, torque_limit: &[f64]) {
        self.torque_off = torque_off;
        for (l, &t) in self.torque_limit.iter_mut().zip(torque_limit) {
            *l = t;
        }
    }

    /// Lifts the robot, turns it by `turn` rad about the vertical through its body and moves
    /// it by `shift` (m, world x, y), as the paper's operator did by hand (Fig. 5a); its
    /// joints and velocities (turned with it) stay as they were.
    pub fn displace(&mut self, turn: f64, shift: (f64, f64)) {
        let q = Rotation::from_rotation_z(turn as Real);
        let rb = &mut self.bodies[self.body];
        let mut pose = *rb.position();
        pose.rotation = q * pose.rotation;
        pose.translation += v3(shift.0, shift.1, 0.0);
        let (lin, ang) = (q * rb.linvel(), q * rb.angvel());
        rb.set_position(pose, true);
        rb.set_linvel(lin, true);
        rb.set_angvel(ang, true);
        let (mb, _) = self
            .multibody_joints
            .get_mut(self.joints[0].handle)
            .expect("the robot's multibody");
        mb.forward_kinematics(&self.bodies, true);
        mb.update_rigid_bodies(&mut self.bodies, false);
        self.recentre_ground();
    }

    /// One tick: these joint targets (rad, joint order of the robot file) for Δt.
    pub fn step(&mut self, targets: &[f64]) {
        assert_eq!(targets.len(), self.joints.len(), "one target per joint");
        // With `servo.quantize` the servos hold what an AX holds: its goal count.
        if self.robot.servo.quantize {
            let held: Vec<f64> = (0..targets.len())
                .map(|n| self.robot.servo_target(n, targets[n]))
                .collect();
            self.physics_step(&held);
        } else {
            self.physics_step(targets);
        }
        self.tick += 1;
        self.recentre_ground();
    }

    /// One tick with the controller's normalised command, mapped as the servo HAL maps it.
    pub fn step_command(&mut self, v: &[f64]) {
        let mut targets = vec![0.0; self.joints.len()];
        self.robot.joint_targets(v, &mut targets);
        self.step(&targets);
    }

    fn physics_step(&mut self, targets: &[f64]) {
        self.applied.clear();
        for (n, &target) in targets.iter().enumerate() {
            let law = self.servo_law(n, target);
            self.applied.push(law.target);
            let j = &self.joints[n];
            let (mb, link) = self
                .multibody_joints
                .get_mut(j.handle)
                .expect("joint exists");
            let data = &mut mb.link_mut(link).expect("link exists").joint.data;
            data.set_motor_position(
                JointAxis::AngX,
                law.target as Real,
                law.kp as Real,
                law.kd as Real,
            );
            data.set_motor_max_force(JointAxis::AngX, law.max_torque as Real);
        }
        self.before.clear();
        for j in &self.joints {
            let rb = &self.bodies[j.child];
            self.before.push(LinkVelocity {
                linvel: rb.linvel(),
                angvel: rb.angvel(),
            });
        }
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        let mut efforts = std::mem::take(&mut self.efforts);
        efforts.clear();
        let contacts: Vec<_> = (0..self.feet.len())
            .map(|leg| self.foot_contact(leg))
            .collect();
        efforts.extend(
            (0..self.joints.len()).map(|n| self.applied_torque(n, &self.before, contacts[n / 3])),
        );
        self.efforts = efforts;
    }

    /// The servo law for joint n: the command, or what a fault makes of it.
    fn servo_law(&self, n: usize, target: f64) -> ServoLaw {
        let s = &self.robot.servo;
        let mut law = ServoLaw {
            target,
            kp: s.kp,
            kd: s.kd,
            max_torque: s.max_torque,
        };
        if self.torque_off & (1 << n) != 0 {
            law.kp = 0.0;
            law.kd = 0.002;
        }
        law.max_torque = law.max_torque.min(self.torque_limit[n]);
        law
    }

    /// The highest ground within the robot's reach of the origin. The robot is built above it:
    /// a foot that started below a heightfield's surface would stay trapped under it (rough
    /// seed 3 did that when the build height came from the origin's corner alone).
    fn highest_ground_near_origin(&self) -> f64 {
        let Some(cell) = self.terrain.cell() else {
            return 0.0;
        };
        let l = &self.robot.links;
        let [bx, by, _] = self.robot.body.size;
        let reach = 0.5 * bx.hypot(by) + l.coxa_length + l.femur_length + l.foot_radius;
        let n = (reach / cell).ceil() as i64 + 1;
        let mut highest = f64::NEG_INFINITY;
        for i in -n..=n {
            for j in -n..=n {
                highest = highest.max(self.terrain.corner_height(i, j));
            }
        }
        highest
    }

    fn build_robot(&mut self, ground_z: f64) {
        let r = self.robot.clone();
        let l = &r.links;
        // Build pose: coxa and femur straight out, tibia straight down, feet just on the ground.
        let z0 = ground_z + l.tibia_length + l.foot_radius + 0.002;
        let [bx, by, bz] = r.body.size;
        let body = self.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(v3(0.0, 0.0, z0))
                .can_sleep(false),
        );
        self.body = body;
        let robot_groups = InteractionGroups::new(ROBOT, GROUND, InteractionTestMode::And);
        let no_collision = InteractionGroups::new(ROBOT, Group::NONE, InteractionTestMode::And);
        self.colliders.insert_with_parent(
            ColliderBuilder::cuboid((bx / 2.0) as Real, (by / 2.0) as Real, (bz / 2.0) as Real)
                .mass(r.body.mass as Real)
                .friction(l.friction as Real)
                .collision_groups(robot_groups),
            body,
            &mut self.bodies,
        );
        let capsule_r = 0.008;
        for leg in &r.legs {
            let (c, s) = (leg.yaw.cos(), leg.yaw.sin());
            let out = [c, s, 0.0];
            let mount = [leg.mount[0], leg.mount[1], z0];
            let knee_x = l.coxa_length + l.femur_length;
            let hip = add(mount, scale(out, l.coxa_length));
            let knee = add(mount, scale(out, knee_x));
            // Coxa about z; femur and tibia about −(leg's left), so positive lifts the knee.
            let pitch_axis = [s, -c, 0.0];
            let segments = [
                (
                    mount,
                    [0.0, 0.0, 1.0],
                    scale(out, l.coxa_length),
                    l.coxa_mass,
                    false,
                ),
                (
                    hip,
                    pitch_axis,
                    scale(out, l.femur_length),
                    l.femur_mass,
                    false,
                ),
                (
                    knee,
                    pitch_axis,
                    [0.0, 0.0, -(l.tibia_length - l.foot_radius)],
                    l.tibia_mass,
                    true,
                ),
            ];
            let mut parent = body;
            for (at, axis, extent, mass, is_tibia) in segments {
                let child = self.bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .translation(v3(at[0], at[1], at[2]))
                        .can_sleep(false),
                );
                self.colliders.insert_with_parent(
                    ColliderBuilder::capsule_from_endpoints(
                        Vector::ZERO,
                        v3(extent[0], extent[1], extent[2]),
                        capsule_r,
                    )
                    .mass(mass as Real)
                    .collision_groups(no_collision),
                    child,
                    &mut self.bodies,
                );
                if is_tibia {
                    let foot = self.colliders.insert_with_parent(
                        ColliderBuilder::ball(l.foot_radius as Real)
                            .translation(v3(0.0, 0.0, -l.tibia_length))
                            .density(0.0)
                            .friction(l.friction as Real)
                            .collision_groups(robot_groups),
                        child,
                        &mut self.bodies,
                    );
                    self.feet.push(foot);
                }
                let rotation =
                    Rotation::from_rotation_arc(Vector::X, v3(axis[0], axis[1], axis[2]));
                let parent_pos = self.bodies[parent].translation();
                let joint_world = v3(at[0], at[1], at[2]);
                let frame1 = Pose::from_parts(joint_world - parent_pos, rotation);
                let frame2 = Pose::from_parts(Vector::ZERO, rotation);
                let kind = JOINT_KINDS[self.joints.len() % 3];
                let jr = r.joint(self.joints.len());
                let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(frame1)
                    .local_frame2(frame2)
                    .limits(
                        JointAxis::AngX,
                        [jr.limits[0] as Real, jr.limits[1] as Real],
                    )
                    .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                    .motor_max_force(JointAxis::AngX, r.servo.max_torque as Real)
                    .contacts_enabled(false)
                    .build();
                let handle = self
                    .multibody_joints
                    .insert(parent, child, joint, true)
                    .unwrap_or_else(|| panic!("{} {kind}: multibody joint inserts", leg.name));
                self.joints.push(JointLink {
                    parent,
                    child,
                    handle,
                    frame1,
                    frame2,
                });
                parent = child;
            }
        }
    }

    /// Flat ground: one large box (1 km square). Rough and stepped: a heightfield patch around
    /// `centre` (m), its corners on the terrain's world grid.
    fn build_ground(&mut self, centre: (f64, f64)) {
        let groups = InteractionGroups::new(GROUND, ROBOT, InteractionTestMode::And);
        let friction = self.robot.links.friction as Real;
        let Some(cell) = self.terrain.cell() else {
            self.ground = self.colliders.insert(
                ColliderBuilder::cuboid(500.0, 500.0, 0.5)
                    .translation(v3(0.0, 0.0, -0.5))
                    .friction(friction)
                    .collision_groups(groups),
            );
            return;
        };
        let (ci, cj) = (
            (centre.0 / cell).round() as i64,
            (centre.1 / cell).round() as i64,
        );
        let half = (PATCH_HALF / cell).round() as i64;
        let n = (2 * half + 1) as usize; // vertices per side
        // Heightfield rows run along local z = −world y (after the +90° turn about x), columns
        // along local x = world x; data is column-major.
        let mut data = vec![0.0; n * n];
        for c in 0..n {
            for row in 0..n {
                let i = ci - half + c as i64;
                let j = cj + half - row as i64;
                data[row + c * n] = self.terrain.corner_height(i, j) as Real;
            }
        }
        let extent = (2 * half) as f64 * cell;
        let heights = rapier3d::geometry::Array2::new(n, n, data);
        let turn = Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2);
        let pose = Pose::from_parts(v3(ci as f64 * cell, cj as f64 * cell, 0.0), turn);
        self.ground = self.colliders.insert(
            ColliderBuilder::heightfield_with_flags(
                heights,
                v3(extent, 1.0, extent),
                HeightFieldFlags::FIX_INTERNAL_EDGES,
            )
            .position(pose)
            .friction(friction)
            .collision_groups(groups),
        );
        self.patch_centre = Some((ci, cj));
    }

    fn recentre_ground(&mut self) {
        let (Some((ci, cj)), Some(cell)) = (self.patch_centre, self.terrain.cell()) else {
            return;
        };
        let p = self.bodies[self.body].translation();
        let (dx, dy) = (p.x as f64 - ci as f64 * cell, p.y as f64 - cj as f64 * cell);
        if dx.abs() > RECENTRE_AT || dy.abs() > RECENTRE_AT {
            self.colliders.remove(
                self.ground,
                &mut self.islands,
                &mut self.bodies,
                &mut self.soft_bodies,
                true,
            );
            self.build_ground((p.x as f64, p.y as f64));
        }
    }

    /// Ground truth of the body.
    pub fn body_state(&self) -> BodyState {
        let rb = &self.bodies[self.body];
        let rot = *rb.rotation();
        let (lin, ang) = (rb.linvel(), rb.angvel());
        let (bl, ba) = (rot.inverse() * lin, rot.inverse() * ang);
        let fwd = rot * Vector::X;
        let up = rot * Vector::Z;
        let t = rb.translation();
        BodyState {
            position: [t.x as f64, t.y as f64, t.z as f64],
            rotation: [rot.x as f64, rot.y as f64, rot.z as f64, rot.w as f64],
            linvel: f3(lin),
            angvel: f3(ang),
            body_linvel: f3(bl),
            body_angvel: f3(ba),
            heading: (fwd.y as f64).atan2(fwd.x as f64),
            tilt: (up.z as f64).clamp(-1.0, 1.0).acos(),
        }
    }

    /// Joint n as its servo reports it: [`Sim::true_joint_state`], or with `servo.quantize`
    /// what an AX would say of it.
    pub fn joint_state(&self, n: usize) -> JointState {
        self.robot.servo_reading(n, &self.true_joint_state(n))
    }

    /// Joint n's angle and rate, from the two links' poses, and its effort: the torque its
    /// servo applied during the last step (crate::effort).
    pub fn true_joint_state(&self, n: usize) -> JointState {
        let j = &self.joints[n];
        let (p, c) = (&self.bodies[j.parent], &self.bodies[j.child]);
        let f1 = *p.position() * j.frame1;
        let f2 = *c.position() * j.frame2;
        let rel = f1.rotation.inverse() * f2.rotation;
        // A rotation about X: (x, w) = (sin θ/2, cos θ/2); with w ≥ 0, θ is in [−π, π].
        let sign = if rel.w < 0.0 { -1.0 } else { 1.0 };
        let position = 2.0 * ((sign * rel.x) as f64).atan2((sign * rel.w) as f64);
        let axis = f1.rotation * Vector::X;
        let velocity = ((c.angvel() - p.angvel()).dot(axis)) as f64;
        JointState {
            position,
            velocity,
            effort: self.efforts.get(n).copied().unwrap_or(0.0),
        }
    }

    /// Every joint's state, in command order.
    pub fn joint_states(&self, out: &mut [JointState]) {
        for (n, s) in out.iter_mut().enumerate() {
            *s = self.joint_state(n);
        }
    }

    /// The position targets the servos held during the last step, after fault overrides.
    pub fn applied_targets(&self) -> &[f64] {
        &self.applied
    }

    /// Joints (legs × 3).
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// A hash of every body's pose and velocity bits: equal hashes, equal states.
    pub fn state_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: f32| {
            for b in x.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        };
        for handle in std::iter::once(self.body).chain(self.joints.iter().map(|j| j.child)) {
            let rb = &self.bodies[handle];
            let t = rb.translation();
            let q = rb.rotation();
            for x in [t.x, t.y, t.z, q.x, q.y, q.z, q.w] {
                eat(x);
            }
            let (l, a) = (rb.linvel(), rb.angvel());
            for x in [l.x, l.y, l.z, a.x, a.y, a.z] {
                eat(x);
            }
        }
        h
    }

    // Access for sensors and tests within the crate.
    pub(crate) fn bodies(&self) -> &RigidBodySet {
        &self.bodies
    }
    pub(crate) fn colliders(&self) -> &ColliderSet {
        &self.colliders
    }
    pub(crate) fn narrow_phase(&self) -> &NarrowPhase {
        &self.narrow_phase
    }
    pub(crate) fn body_handle(&self) -> RigidBodyHandle {
        self.body
    }
    pub(crate) fn ground_handle(&self) -> ColliderHandle {
        self.ground
    }
    pub(crate) fn foot_handle(&self, leg: usize) -> ColliderHandle {
        self.feet[leg]
    }
    /// Joint n's position and axis in the world frame (for validation and plots).
    pub fn joint_axis(&self, n: usize) -> ([f64; 3], [f64; 3]) {
        let (p, a) = self.joint_axis_world(n);
        (f3(p), f3(a))
    }

    pub(crate) fn joint_axis_world(&self, n: usize) -> (Vector, Vector) {
        let j = &self.joints[n];
        let f1 = *self.bodies[j.parent].position() * j.frame1;
        (f1.translation, f1.rotation * Vector::X)
    }

    pub(crate) fn link_handle(&self, n: usize) -> RigidBodyHandle {
        self.joints[n].child
    }

    /// Mass (kg) and world centre of mass (m) of the link that joint n moves.
    pub fn link_mass(&self, n: usize) -> (f64, [f64; 3]) {
        let rb = &self.bodies[self.joints[n].child];
        (rb.mass() as f64, f3(rb.center_of_mass()))
    }

    /// Centre of the terrain patch under the robot (m), None on flat ground.
    pub fn ground_patch_centre(&self) -> Option<(f64, f64)> {
        let cell = self.terrain.cell()?;
        self.patch_centre
            .map(|(i, j)| (i as f64 * cell, j as f64 * cell))
    }
}

const JOINT_KINDS: [&str; 3] = ["coxa", "femur", "tibia"];

fn v3(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as Real, y as Real, z as Real)
}

fn f3(v: Vector) -> [f64; 3] {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
