//! The simulated world in rapier (f64): robots as multibodies, the object as a free body, one
//! fixed impulse joint per grasp, the scripted human, and each robot's sensors.
//!
//! The world holds the *true* models ([`TeamModel`], the scripted human); agents only get
//! [`LocalSensors`]. It is built by `setup` and stepped by rapier
//! ([`World::step`]) or by an engine outside it ([`World::step_to`], the analytic one).

pub mod grasp;
/// The scripted human lives in the model layer (the leader's oracle reads it too).
pub use crate::model::human;
pub mod robot;

use nalgebra::DVector;
use rapier3d_f64::prelude::*;

use crate::math::glam::{pose_from_na, pose_to_na, vec_from_na, vec_to_na};
use crate::math::{Iso3, Vec3, Vec6, stack};
pub use crate::team::ObjectSpec;
use crate::team::{JointWrench, LocalSensors, RobotId, TeamModel, TeamState};
use grasp::{separation, wrench_from_impulses};
use human::HumanModel;
use robot::RobotBodies;

/// A run that went numerically wrong: where and when.
#[derive(Debug, thiserror::Error)]
#[error("non-finite {quantity} at tick {tick} (t = {time_s:.3} s)")]
pub struct NonFinite {
    pub tick: u64,
    pub time_s: f64,
    pub quantity: String,
}

/// The object before a step: pose, COM velocity and angular velocity, Σ_h (world).
struct StepStart {
    x0: Iso3,
    v0: Vec3,
    w0: Vec3,
    p_h0: Vec3,
}

/// Ground-truth state after a step, for recording and tests (never given to agents).
#[derive(Clone, Debug, Default)]
pub struct Truth {
    /// h_i at Σ_h, world [N; N·m], per robot.
    pub grasp_wrenches: Vec<Vec6>,
    /// The human wrench applied during the step, at Σ_h [N; N·m].
    pub human_wrench: Vec6,
    /// Per grasp: (position [m], angle [rad]) between the joint frames after the step.
    pub separations: Vec<(f64, f64)>,
    /// Newton–Euler residual on the object at its COM over the step [N; N·m]:
    /// M (v⁺ − v⁻)/dt + [0; ω × Iω] − (Σ grasp wrenches + human + gravity).
    pub newton_residual: Vec6,
}

pub struct World {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    /// The true closed chain: robot model, placements, grasp frames, object, friction, gravity.
    pub team: TeamModel,
    pub robots: Vec<RobotBodies>,
    pub grasps: Vec<ImpulseJointHandle>,
    pub object: RigidBodyHandle,
    pub human: HumanModel,
    pub truth: Truth,
    pub tick: u64,
    pub dt: f64,
    substeps: usize,
    implicit_coriolis: bool,
    /// Per grasp, the joint's two world frames and the wrench it applied: kept between steps so
    /// that a step allocates nothing.
    frames: Vec<(Pose, Pose)>,
    wrenches: Vec<JointWrench>,
}

/// Rapier's solver settings (`physics.*`).
#[derive(Clone, Copy, Debug)]
pub struct Solver {
    /// Step [s].
    pub dt_s: f64,
    /// Solver iterations (substeps) per step.
    pub substeps: usize,
    /// PGS iterations per substep.
    pub pgs_iterations: usize,
    /// rapier's semi-implicit Coriolis terms in the robots' free accelerations
    /// (`physics.coriolis`).
    pub implicit_coriolis: bool,
    /// Grasp rows swept both ways on alternate passes (`physics.joint_sweeps = "symmetric"`).
    pub symmetric_joint_sweeps: bool,
    /// Grasp rows solved together, exactly (`physics.joint_sweeps = "exact"`).
    pub exact_grasp_solve: bool,
}

impl World {
    /// The world of a team: the object at `initial.x_wo`, each robot at its placement and
    /// initial joints, its tool welded to the object where it is, the human, the solver.
    pub fn new(team: TeamModel, initial: &TeamState, human: HumanModel, solver: Solver) -> World {
        let params = IntegrationParameters {
            dt: solver.dt_s,
            num_solver_iterations: solver.substeps,
            num_internal_pgs_iterations: solver.pgs_iterations,
            // No colliders exist (bodies interact through joints only), so continuous
            // collision detection can never act; 0 skips its per-body bookkeeping (the fast-
            // motion test of every body each step: 7 k of the 518 k instructions of a tick at
            // N = 3, callgrind; metrics.csv of the reference runs byte-identical).
            max_ccd_substeps: 0,
            symmetric_generic_joint_sweeps: solver.symmetric_joint_sweeps,
            exact_star_joint_solve: solver.exact_grasp_solve,
            ..IntegrationParameters::default()
        };
        let mut world = World {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            pipeline: PhysicsPipeline::new(),
            params,
            robots: vec![],
            grasps: vec![],
            object: RigidBodyHandle::invalid(),
            human,
            truth: Truth::default(),
            tick: 0,
            dt: solver.dt_s,
            substeps: solver.substeps,
            implicit_coriolis: solver.implicit_coriolis,
            frames: vec![],
            wrenches: vec![],
            team,
        };
        world.insert_object(&initial.x_wo);
        for i in 0..world.team.robots() {
            world.insert_grasped_robot(i, initial.q[i].as_slice());
        }
        let n = world.robots.len();
        world.truth = Truth {
            grasp_wrenches: vec![Vec6::zeros(); n],
            separations: vec![(0.0, 0.0); n],
            ..Truth::default()
        };
        world
    }

    /// The object: a free body with the cylinder's mass properties, at `x_wo`.
    fn insert_object(&mut self, x_wo: &Iso3) {
        let spec = &self.team.object;
        let i_o = &spec.inertia;
        let obj_mp = MassProperties::new(
            rapier3d_f64::math::Vector::ZERO,
            spec.mass_kg,
            rapier3d_f64::math::Vector::new(i_o[(0, 0)], i_o[(1, 1)], i_o[(2, 2)]),
        );
        self.object = self.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(pose_from_na(x_wo))
                .additional_mass_properties(obj_mp)
                .can_sleep(false)
                .build(),
        );
        self.bodies[self.object].recompute_mass_properties_from_colliders(&self.colliders);
    }

    /// Robot `i` at its placement and joints `q0`, its tool frame welded to the object where
    /// it is now.
    fn insert_grasped_robot(&mut self, i: usize, q0: &[f64]) {
        let t = &self.team;
        let rb = robot::insert_robot(
            &t.model,
            &t.placements[i],
            q0,
            t.joint_friction,
            &mut self.bodies,
            &self.colliders,
            &mut self.multibody_joints,
        );
        // rapier's semi-implicit Coriolis terms or the explicit ones (`physics.coriolis`).
        self.multibody_joints
            .get_multibody_mut(rb.multibody)
            .expect("inserted above")
            .set_implicit_coriolis(self.implicit_coriolis);
        let (x_eg, x_og) = t.grasp_frames[i];
        let joint = FixedJointBuilder::new()
            .local_frame1(pose_from_na(&x_eg))
            .local_frame2(pose_from_na(&x_og))
            .build();
        let ee = rb.links[t.ee_body];
        let jh = self.impulse_joints.insert(ee, self.object, joint, true);
        self.grasps.push(jh);
        self.robots.push(rb);
    }

    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Robot `i`'s own sensors at the current tick.
    pub fn sense(&self, robot: impl Into<RobotId>) -> LocalSensors {
        let n = self.team.model.ndof();
        let mut s = LocalSensors {
            tick: 0,
            time_s: 0.0,
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            grasp_wrench: Vec6::zeros(),
        };
        self.sense_into(robot, &mut s);
        s
    }

    /// [`World::sense`] into `s` (its q and q̇ of the robot's size; no allocation).
    pub fn sense_into(&self, robot: impl Into<RobotId>, s: &mut LocalSensors) {
        let i = robot.into().0;
        let r = &self.robots[i];
        let mb = self
            .multibody_joints
            .get_multibody(r.multibody)
            .expect("robot multibody");
        r.joint_state_into(mb, &mut s.q, &mut s.qd);
        s.tick = self.tick;
        s.time_s = self.time_s();
        s.grasp_wrench = self.truth.grasp_wrenches[i];
    }

    /// Clears last step's user forces on every body.
    pub fn clear_forces(&mut self) {
        for (_, rb) in self.bodies.iter_mut() {
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
    }

    /// Saturates `tau` at the URDF effort limits, applies it, returns how many joints saturated.
    pub fn actuate(&mut self, robot: impl Into<RobotId>, tau: &mut DVector<f64>) -> usize {
        let i = robot.into().0;
        let mut saturated = 0;
        for (t, j) in tau.iter_mut().zip(&self.team.model.joints) {
            if t.abs() > j.effort {
                *t = t.clamp(-j.effort, j.effort);
                saturated += 1;
            }
        }
        self.robots[i].apply_torques(tau, &mut self.bodies, &self.team.model.joints);
        saturated
    }

    /// Object pose (world ← object).
    pub fn object_pose(&self) -> Iso3 {
        pose_to_na(self.bodies[self.object].position())
    }

    /// Object COM velocity and angular velocity, world.
    pub fn object_velocity(&self) -> (Vec3, Vec3) {
        let rb = &self.bodies[self.object];
        (vec_to_na(rb.linvel()), vec_to_na(rb.angvel()))
    }

    /// Human grasp point Σ_h: position and velocity, world.
    pub fn human_point(&self) -> (Vec3, Vec3) {
        let x = self.object_pose();
        let p = x * nalgebra::Point3::from(self.team.object.human_point);
        let (v, w) = self.object_velocity();
        (p.coords, v + w.cross(&(p.coords - x.translation.vector)))
    }

    /// Applies the scripted human force at its grasp point for this tick.
    pub fn apply_human(&mut self) {
        let (p, v) = self.human_point();
        let f = self.human.force(self.time_s(), &p, &v);
        self.bodies[self.object].add_force_at_point(vec_from_na(&f), vec_from_na(&p), true);
        self.truth.human_wrench = stack(&f, &Vec3::zeros());
    }

    /// Joint frames (f1, f2) of every grasp at the current poses (on the robot and on the
    /// object, world), into `out`.
    fn grasp_frames_into(&self, out: &mut Vec<(Pose, Pose)>) {
        out.clear();
        out.extend(self.grasps.iter().map(|&h| {
            let j = self.impulse_joints.get(h).expect("grasp joint");
            (
                *self.bodies[j.body1()].position() * j.data.local_frame1,
                *self.bodies[j.body2()].position() * j.data.local_frame2,
            )
        }));
    }

    /// [`World::grasp_frames_into`] into a new vector.
    fn grasp_frames(&self) -> Vec<(Pose, Pose)> {
        let mut frames = Vec::with_capacity(self.grasps.len());
        self.grasp_frames_into(&mut frames);
        frames
    }

    /// World positions of the grasp points (the object-side joint frames) [m].
    pub fn grasp_points_world(&self) -> Vec<Vec3> {
        self.grasp_frames()
            .iter()
            .map(|(_, f2)| vec_to_na(f2.translation))
            .collect()
    }

    /// What the truth after a step is computed against: the object's pose and twist and Σ_h
    /// before it.
    fn step_start(&self) -> StepStart {
        let (v0, w0) = self.object_velocity();
        StepStart {
            x0: self.object_pose(),
            v0,
            w0,
            p_h0: self.human_point().0,
        }
    }

    /// One rapier step; updates the grasp-wrench sensors and the truth, then checks that the
    /// state is finite.
    pub fn step(&mut self) -> Result<(), NonFinite> {
        let mut frames = std::mem::take(&mut self.frames);
        self.grasp_frames_into(&mut frames);
        let start = self.step_start();
        self.pipeline.step(
            vec_from_na(&self.team.gravity),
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
        self.tick += 1;
        let h_sub = self.dt / self.substeps as f64;
        let mut wrenches = std::mem::take(&mut self.wrenches);
        wrenches.clear();
        wrenches.extend(self.grasps.iter().zip(&frames).map(|(&h, (f1, f2))| {
            let imp = self.impulse_joints.get(h).expect("grasp joint").impulses;
            wrench_from_impulses(&imp, f1, f2, h_sub)
        }));
        self.frames = frames;
        let result = self.finish_step(&start, &wrenches);
        self.wrenches = wrenches;
        result
    }

    /// A step integrated outside rapier (the analytic engine): `state` after it and what each
    /// grasp applied on the object during it. The state is written into the rapier bodies,
    /// which then only hold it, so that sensors, recording and checks are the same code for
    /// every engine.
    pub fn step_to(
        &mut self,
        state: &TeamState,
        wrenches: &[JointWrench],
    ) -> Result<(), NonFinite> {
        let start = self.step_start();
        self.tick += 1;
        if !state
            .q
            .iter()
            .chain(&state.qd)
            .all(|v| v.iter().all(|x| x.is_finite()))
        {
            return Err(NonFinite {
                tick: self.tick,
                time_s: self.time_s(),
                quantity: "joint state (analytic engine)".into(),
            });
        }
        self.set_state(state);
        self.finish_step(&start, wrenches)
    }

    /// The truth after a step: the grasp wrenches at Σ_h, the grasps' separations and the
    /// object's Newton–Euler residual at its COM; then the finiteness check.
    fn finish_step(
        &mut self,
        start: &StepStart,
        wrenches: &[JointWrench],
    ) -> Result<(), NonFinite> {
        let StepStart { x0, v0, w0, p_h0 } = start;
        self.truth.grasp_wrenches.clear();
        self.truth
            .grasp_wrenches
            .extend(wrenches.iter().map(|w| w.about(p_h0)));
        let mut frames = std::mem::take(&mut self.frames);
        self.grasp_frames_into(&mut frames);
        self.truth.separations.clear();
        self.truth
            .separations
            .extend(frames.iter().map(|(a, b)| separation(a, b)));
        self.frames = frames;
        let com0 = x0.translation.vector;
        let (v1, w1) = self.object_velocity();
        let spec = &self.team.object;
        let m = spec.mass_kg;
        let r = x0.rotation.to_rotation_matrix().into_inner();
        let i_w = r * spec.inertia * r.transpose();
        let mut applied = stack(&(m * self.team.gravity), &Vec3::zeros());
        for w in wrenches {
            applied += w.about(&com0);
        }
        applied += crate::math::transport_wrench(&self.truth.human_wrench, p_h0, &com0);
        let inertial = stack(
            &(m * (v1 - v0) / self.dt),
            &(i_w * (w1 - w0) / self.dt + w0.cross(&(i_w * w0))),
        );
        self.truth.newton_residual = inertial - applied;
        self.check_finite()
    }

    fn check_finite(&self) -> Result<(), NonFinite> {
        let fail = |quantity: String| NonFinite {
            tick: self.tick,
            time_s: self.time_s(),
            quantity,
        };
        let x = self.object_pose();
        let (v, w) = self.object_velocity();
        if !(x.translation.vector.iter().all(|c| c.is_finite())
            && x.rotation.coords.iter().all(|c| c.is_finite()))
        {
            return Err(fail("object pose".into()));
        }
        if !(v.iter().chain(w.iter()).all(|c| c.is_finite())) {
            return Err(fail("object velocity".into()));
        }
        for (i, r) in self.robots.iter().enumerate() {
            let (q, qd) = r.joint_state(&self.multibody_joints);
            for (k, j) in self.team.model.joints.iter().enumerate() {
                if !q[k].is_finite() {
                    return Err(fail(format!(
                        "position of joint {} of robot {}",
                        j.name,
                        i + 1
                    )));
                }
                if !qd[k].is_finite() {
                    return Err(fail(format!(
                        "velocity of joint {} of robot {}",
                        j.name,
                        i + 1
                    )));
                }
            }
            if !self.truth.grasp_wrenches[i].iter().all(|c| c.is_finite()) {
                return Err(fail(format!("grasp wrench of robot {}", i + 1)));
            }
        }
        Ok(())
    }

    /// World poses of robot `i`'s links (model order).
    pub fn link_poses(&self, robot: impl Into<RobotId>) -> Vec<Iso3> {
        let i = robot.into().0;
        self.robots[i].link_poses(&self.bodies)
    }

    /// Joint state of robot `i` (q, q̇), for recording and tests.
    pub fn joint_state(&self, robot: impl Into<RobotId>) -> (DVector<f64>, DVector<f64>) {
        let i = robot.into().0;
        self.robots[i].joint_state(&self.multibody_joints)
    }

    /// Rapier's multibody of robot `i` (tests compare the model with it).
    pub fn multibody(&self, robot: impl Into<RobotId>) -> &Multibody {
        let i = robot.into().0;
        self.multibody_joints
            .get_multibody(self.robots[i].multibody)
            .expect("robot multibody")
    }

    /// Mutable access for tests that query rapier (e.g. `dof_inverse_inertia`).
    pub fn multibody_mut_and_bodies(
        &mut self,
        robot: impl Into<RobotId>,
    ) -> (&mut Multibody, &RigidBodySet) {
        let i = robot.into().0;
        (
            self.multibody_joints
                .get_multibody_mut(self.robots[i].multibody)
                .expect("robot multibody"),
            &self.bodies,
        )
    }

    /// The chain's state: every robot's joints and the object's pose and twist.
    pub fn state(&self) -> TeamState {
        let (q, qd) = (0..self.robots.len()).map(|i| self.joint_state(i)).unzip();
        let (v_o, w_o) = self.object_velocity();
        TeamState {
            q,
            qd,
            x_wo: self.object_pose(),
            v_o,
            w_o,
        }
    }

    /// Writes a chain state into the rapier bodies (an engine's step, a test's initial state):
    /// the coordinates and the links' poses, not rapier's body Jacobians, which only rapier's
    /// own step reads (and recomputes first after this, see patches/README.md).
    pub fn set_state(&mut self, state: &TeamState) {
        for i in 0..self.robots.len() {
            self.write_joint_state(
                RobotId(i),
                state.q[i].as_slice(),
                state.qd[i].as_slice(),
                false,
            );
        }
        self.set_object_state(&state.x_wo, &state.v_o, &state.w_o);
    }

    /// Sets the object's pose and COM twist.
    pub fn set_object_state(&mut self, x_wo: &Iso3, v: &Vec3, w: &Vec3) {
        let rb = &mut self.bodies[self.object];
        rb.set_position(pose_from_na(x_wo), true);
        rb.set_linvel(vec_from_na(v), true);
        rb.set_angvel(vec_from_na(w), true);
    }

    /// Mass properties (mass, world COM) of a rapier body.
    pub fn body_mass_and_com(&self, h: RigidBodyHandle) -> (f64, Vec3) {
        let rb = &self.bodies[h];
        (rb.mass(), vec_to_na(rb.center_of_mass()))
    }

    /// Sets the joint state of robot `i` (rapier's link poses and body Jacobians follow).
    pub fn set_joint_state(&mut self, robot: impl Into<RobotId>, q: &[f64], qd: &[f64]) {
        self.write_joint_state(robot.into(), q, qd, true);
    }

    /// [`World::set_joint_state`]; with `jacobians = false` rapier's body Jacobians are left
    /// stale (its next step recomputes them).
    fn write_joint_state(&mut self, robot: RobotId, q: &[f64], qd: &[f64], jacobians: bool) {
        let rb = &self.robots[robot.0];
        let mb = self
            .multibody_joints
            .get_multibody_mut(rb.multibody)
            .expect("robot multibody");
        let (q_now, _) = rb.joint_state_of(mb);
        let mut disp = vec![0.0; mb.ndofs()];
        for (k, &d) in rb.dof.iter().enumerate() {
            disp[d] = q[k] - q_now[k];
        }
        mb.apply_displacements(&disp);
        let mut v = mb.generalized_velocity_mut();
        for (k, &d) in rb.dof.iter().enumerate() {
            v[d] = qd[k];
        }
        if jacobians {
            mb.forward_kinematics(&self.bodies, false);
        } else {
            mb.forward_kinematics_poses(&self.bodies, false);
        }
        mb.update_rigid_bodies(&mut self.bodies, true);
    }
}
