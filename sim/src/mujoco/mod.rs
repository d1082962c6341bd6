//! The MuJoCo engine (3.17 through `mujoco-rs`): the robot file as MJCF ([`mjcf`]), position
//! actuators with the servo's gains and torque limit, the implicit-fast integrator in two 5 ms
//! steps per 10 ms tick, soft contacts. The servo laws of a step become the actuators'
//! parameters (a fault changes kp, kv and the force range); efforts are the actuators' forces,
//! the torque MuJoCo applied, where rapier's are reconstructed (docs/DESIGN.md §4).
//!
//! One [`Physics::step`] is: actuator parameters and targets from the servo laws → `mj_step` ×2 →
//! kinematics at the new state (so frames and contacts read consistently) → re-centre the
//! heightfield if the robot neared its edge.

mod mjcf;

use crate::contacts::FootContact;
use crate::engine::{BodyState, DT, build_height};
use crate::engine::{EngineError, Physics, ServoLaw, StateHasher};
use crate::terrain::{Patch, Terrain};
use glam::{DQuat, DVec3};
use hal::robot::RobotFile;
use hal::servo::JointState;
use mujoco_rs::prelude::*;

/// MuJoCo steps per tick on the plane: at one 10 ms step the default soft contact (time
/// constant 20 ms, two steps) makes the 1.5 kg robot bounce on its feet; at 5 ms it stands
/// (shared/notes/learning.md's prototype used 5 ms too).
const SUBSTEPS_PLANE: usize = 2;
/// On a heightfield a foot meets the prisms of several cells at once, one contact each, and at
/// 5 ms those stiffer contacts bounced the standing robot ±1.5 mm at 18 Hz, its feet carrying
/// 0–27 N of its 14.7 N (on a heightfield of zeros too); at 2.5 ms it stands on every terrain
/// (`cargo run --release -p sim --example standing_efforts --features mujoco`).
const SUBSTEPS_HEIGHTFIELD: usize = 4;

/// The free joint's coordinates (position 3 + quaternion 4) and velocities (3 + 3).
const FREE_NQ: usize = 7;
const FREE_NV: usize = 6;

/// The hexapod as a MuJoCo model and its data.
pub(crate) struct MujocoWorld {
    terrain: Terrain,
    data: MjData<Box<MjModel>>,
    body: usize,
    ground: usize,
    feet: Vec<usize>,
    /// The patch the heightfield holds (None for flat ground).
    patch: Option<Patch>,
    /// The laws the actuators were last set to.
    laws: Vec<ServoLaw>,
    /// Each actuator's force, the mean over the last tick's substeps.
    efforts: Vec<f64>,
    /// MuJoCo steps per tick.
    substeps: usize,
}

/// MuJoCo writes its warnings to stdout and to `MUJOCO_LOG.TXT` in the working directory:
/// neither, here (stdout carries `--json`); the one warning that matters, an unstable step,
/// is checked after every step instead ([`MujocoWorld::check_stable`]).
static QUIET: std::sync::Once = std::sync::Once::new();

impl MujocoWorld {
    /// The robot in its build pose at the origin facing +x, feet just above `terrain`.
    pub(crate) fn new(robot: &RobotFile, terrain: Terrain) -> Result<Self, EngineError> {
        // SAFETY: every use of MuJoCo in this crate comes after this call, which runs once
        // and blocks every other caller until it is done.
        QUIET.call_once(|| unsafe {
            set_log_config(
                log_config()
                    .with_logto_console(false)
                    .with_logto_file(false),
            )
        });
        let substeps = match terrain.cell() {
            Some(_) => SUBSTEPS_HEIGHTFIELD,
            None => SUBSTEPS_PLANE,
        };
        let dt = DT / substeps as f64;
        let xml = mjcf::mjcf(robot, &terrain, build_height(robot, &terrain), dt);
        let model =
            MjModel::from_xml_string(&xml).map_err(|e| EngineError::Model(e.to_string()))?;
        let id = |kind, name: &str| {
            model
                .name_to_id(kind, name)
                .ok_or_else(|| EngineError::Model(format!("the generated model has no `{name}`")))
        };
        let body = id(MjtObjBase::mjOBJ_BODY, mjcf::BODY)?;
        let ground = id(MjtObjBase::mjOBJ_GEOM, mjcf::GROUND)?;
        let feet = (0..robot.legs.len())
            .map(|leg| id(MjtObjBase::mjOBJ_GEOM, &mjcf::foot_name(robot, leg)))
            .collect::<Result<Vec<_>, _>>()?;
        let joints = robot.joint_count();
        let (nq, nv) = (model.ffi().nq as usize, model.ffi().nv as usize);
        if nq != FREE_NQ + joints || nv != FREE_NV + joints {
            return Err(EngineError::Model(format!(
                "expected {} coordinates and {} velocities, the model has {nq} and {nv}",
                FREE_NQ + joints,
                FREE_NV + joints
            )));
        }
        let mut world = MujocoWorld {
            terrain,
            data: MjData::new(Box::new(model)),
            body,
            ground,
            feet,
            patch: None,
            laws: Vec::new(),
            efforts: vec![0.0; joints],
            substeps,
        };
        world.fill_ground((0.0, 0.0));
        world.data.forward();
        Ok(world)
    }

    /// Fills the heightfield with the terrain's corners around `centre` (m) and moves it there.
    fn fill_ground(&mut self, centre: (f64, f64)) {
        let (Some(patch), Some(cell)) = (Patch::around(&self.terrain, centre), self.terrain.cell())
        else {
            return;
        };
        let Patch { ci, cj, half } = patch;
        let n = patch.side();
        let terrain = self.terrain;
        // Row r runs along y from −extent, column c along x from −extent; row-major.
        let corner = |k: usize| {
            let (r, c) = ((k / n) as i64, (k % n) as i64);
            terrain.corner_height(ci - half + c, cj - half + r)
        };
        let lo = terrain
            .lowest()
            .unwrap_or_else(|| (0..n * n).map(corner).fold(f64::INFINITY, f64::min));
        let elevation = terrain.patch_span().max(1e-3);
        // SAFETY: only the heightfield's values change; every size, count and address stays
        // as compiled.
        let model = unsafe { self.data.model_mut() };
        for (k, h) in model.hfield_data_mut().iter_mut().enumerate() {
            *h = ((corner(k) - lo) / elevation) as f32;
        }
        // The heightfield's mocap body (the model's only one).
        self.data.mocap_pos_mut()[0] = [ci as f64 * cell, cj as f64 * cell, lo];
        self.patch = Some(patch);
    }

    fn recentre_ground(&mut self) {
        let (Some(patch), Some(cell)) = (self.patch, self.terrain.cell()) else {
            return;
        };
        let q = self.data.qpos();
        let at = (q[0], q[1]);
        if patch.strayed(cell, at) {
            self.fill_ground(at);
            self.data.kinematics();
        }
    }

    /// The actuators' parameters for these laws, written only where they changed.
    fn set_actuators(&mut self, laws: &[ServoLaw]) {
        for (n, law) in laws.iter().enumerate() {
            if self.laws.get(n) == Some(law) {
                continue;
            }
            // SAFETY: only actuator parameters change (a value, never an index); sizes stay
            // as compiled.
            let model = unsafe { self.data.model_mut() };
            let gain = unsafe { model.actuator_gainprm_mut() };
            gain[n][0] = law.kp;
            let bias = &mut model.actuator_biasprm_mut()[n];
            bias[1] = -law.kp;
            bias[2] = -law.kd;
            model.actuator_forcerange_mut()[n] = [-law.max_torque, law.max_torque];
        }
        self.laws.clear();
        self.laws.extend_from_slice(laws);
        for (c, law) in self.data.ctrl_mut().iter_mut().zip(laws) {
            *c = law.target;
        }
    }

    /// MuJoCo resets a simulation whose accelerations blow up (and warns): the robot would
    /// reappear in its build pose. That is no run to go on with, so it stops here, saying so.
    fn check_stable(&self) {
        let bad = &self.data.warning()[MjtWarning::mjWARN_BADQACC as usize];
        assert!(
            bad.number == 0,
            "MuJoCo became unstable at {:.2} s of simulated time (NaN, Inf or huge \
             accelerations at dof {}) and reset the robot",
            self.data.time(),
            bad.lastinfo
        );
    }

    fn rotation(&self) -> DQuat {
        let q = self.data.qpos();
        DQuat::from_xyzw(q[4], q[5], q[6], q[3]).normalize()
    }
}

impl Physics for MujocoWorld {
    fn step(&mut self, laws: &[ServoLaw]) {
        self.set_actuators(laws);
        self.efforts.fill(0.0);
        for _ in 0..self.substeps {
            self.data.step();
            self.check_stable();
            for (e, f) in self.efforts.iter_mut().zip(self.data.actuator_force()) {
                *e += f / self.substeps as f64;
            }
        }
        self.data.kinematics();
        self.recentre_ground();
    }

    fn body_state(&self) -> BodyState {
        let (q, qd) = (self.data.qpos(), self.data.qvel());
        let rot = self.rotation();
        let lin = DVec3::new(qd[0], qd[1], qd[2]);
        // A free joint's angular velocity is in the body's frame.
        let body_ang = DVec3::new(qd[3], qd[4], qd[5]);
        let ang = rot * body_ang;
        let fwd = rot * DVec3::X;
        let up = rot * DVec3::Z;
        BodyState {
            position: [q[0], q[1], q[2]],
            rotation: [rot.x, rot.y, rot.z, rot.w],
            linvel: lin.to_array(),
            angvel: ang.to_array(),
            body_linvel: (rot.inverse() * lin).to_array(),
            body_angvel: body_ang.to_array(),
            heading: fwd.y.atan2(fwd.x),
            tilt: up.z.clamp(-1.0, 1.0).acos(),
        }
    }

    fn joint_state(&self, n: usize) -> JointState {
        JointState {
            position: self.data.qpos()[FREE_NQ + n],
            velocity: self.data.qvel()[FREE_NV + n],
            effort: self.efforts[n],
        }
    }

    fn point_velocity(&self, point: [f64; 3]) -> [f64; 3] {
        let s = self.body_state();
        let r = DVec3::from_array(point) - DVec3::from_array(s.position);
        (DVec3::from_array(s.linvel) + DVec3::from_array(s.angvel).cross(r)).to_array()
    }

    /// MuJoCo's contact frame has the normal first, pointing from geom1 to geom2; the force
    /// in it is geom1's on geom2, so it flips when the foot is geom1.
    fn foot_position(&self, leg: usize) -> [f64; 3] {
        self.data.geom_xpos()[self.feet[leg]]
    }

    fn foot_contact(&self, leg: usize) -> Option<FootContact> {
        let foot = self.feet[leg] as i32;
        let ground = self.ground as i32;
        let mut force = DVec3::ZERO;
        let mut moment_point = DVec3::ZERO;
        let mut total_normal = 0.0;
        for (k, c) in self.data.contact().iter().enumerate() {
            let foot_second = c.geom1 == ground && c.geom2 == foot;
            if !(foot_second || c.geom1 == foot && c.geom2 == ground) {
                continue;
            }
            let f = self.data.contact_force(k);
            let axis =
                |i: usize| DVec3::new(c.frame[3 * i], c.frame[3 * i + 1], c.frame[3 * i + 2]);
            let on_second = axis(0) * f[0] + axis(1) * f[1] + axis(2) * f[2];
            force += if foot_second { on_second } else { -on_second };
            moment_point += DVec3::from_array(c.pos) * f[0];
            total_normal += f[0];
        }
        if total_normal <= 0.0 {
            return None;
        }
        Some(FootContact {
            point: (moment_point / total_normal).to_array(),
            force: force.to_array(),
        })
    }

    fn displace(&mut self, turn: f64, shift: (f64, f64)) {
        let q = DQuat::from_rotation_z(turn);
        let rot = q * self.rotation();
        let qpos = self.data.qpos_mut();
        qpos[0] += shift.0;
        qpos[1] += shift.1;
        qpos[3..7].copy_from_slice(&[rot.w, rot.x, rot.y, rot.z]);
        // The linear velocity is the world's, so it turns; the angular is the body's already.
        let qvel = self.data.qvel_mut();
        let lin = q * DVec3::new(qvel[0], qvel[1], qvel[2]);
        qvel[..3].copy_from_slice(&lin.to_array());
        self.data.kinematics();
        self.recentre_ground();
    }

    fn state_hash(&self) -> u64 {
        let mut h = StateHasher::new();
        for x in self.data.qpos().iter().chain(self.data.qvel()) {
            h.eat(&x.to_bits().to_le_bytes());
        }
        h.finish()
    }

    fn joint_axis(&self, n: usize) -> ([f64; 3], [f64; 3]) {
        // Joint 0 is the free joint.
        (self.data.xanchor()[n + 1], self.data.xaxis()[n + 1])
    }

    fn link_mass(&self, n: usize) -> (f64, [f64; 3]) {
        // Bodies: 0 the world, then the robot's body, then each leg's coxa, femur, tibia.
        let b = self.body + 1 + n;
        (self.data.model().body_mass()[b], self.data.xipos()[b])
    }

    fn ground_patch_centre(&self) -> Option<(f64, f64)> {
        let cell = self.terrain.cell()?;
        self.patch.map(|p| (p.ci as f64 * cell, p.cj as f64 * cell))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The heightfield holds the terrain's corners where rapier's holds them: a ray straight
    /// down onto a grid corner meets the ground at that corner's height, before and after the
    /// patch follows the robot.
    #[test]
    fn the_heightfield_has_the_terrains_corner_heights_at_their_world_positions() {
        let (robot, _) = RobotFile::open(hal::robot::DEFAULT).unwrap();
        for spec in ["rough", "tiles:1cm", "slope:3"] {
            corners_where_the_terrain_says(&robot, Terrain::named(spec, 5).unwrap());
        }
    }

    fn corners_where_the_terrain_says(robot: &RobotFile, terrain: Terrain) {
        let mut world = MujocoWorld::new(robot, terrain).unwrap();
        let cell = terrain.cell().unwrap();
        for centre in [(0.0, 0.0), (3.1, -2.4)] {
            world.fill_ground(centre);
            world.data.forward();
            let (ci, cj) = (
                (centre.0 / cell).round() as i64,
                (centre.1 / cell).round() as i64,
            );
            // Corners 0.35, 0.55 and 3.6 m from the centre, whatever the grid.
            let corner = |dx: f64, dy: f64| (ci + (dx / cell) as i64, cj + (dy / cell) as i64);
            for (i, j) in [corner(0.35, -0.15), corner(-0.55, 0.25), corner(2.0, 3.0)] {
                let (x, y) = (i as f64 * cell, j as f64 * cell);
                let (geom, dist) =
                    world
                        .data
                        .ray(&[x, y, 1.0], &[0.0, 0.0, -1.0], None, true, None, None);
                assert_eq!(geom, Some(world.ground), "the ray meets the ground");
                let height = 1.0 - dist;
                let want = terrain.corner_height(i, j);
                assert!(
                    (height - want).abs() < 1e-4,
                    "{terrain}: corner ({i}, {j}): {height:.5} m, the terrain says {want:.5}"
                );
            }
        }
    }

    /// A servo far too stiff for the step makes MuJoCo blow up and reset; the world stops
    /// there rather than walk on from the build pose.
    #[test]
    #[should_panic(expected = "MuJoCo became unstable")]
    fn an_unstable_step_stops_the_run() {
        let (robot, _) = RobotFile::open(hal::robot::DEFAULT).unwrap();
        let mut world = MujocoWorld::new(&robot, Terrain::Flat).unwrap();
        let law = ServoLaw {
            target: 1.0,
            kp: 1e12,
            kd: 0.0,
            max_torque: f64::INFINITY,
        };
        for _ in 0..100 {
            world.step(&[law; 18]);
        }
    }
}
