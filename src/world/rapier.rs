//! The rapier engine (f64): robots as multibodies, the object as a free body, one fixed
//! impulse joint per grasp (docs/architecture.md, "The physics with rapier"). It keeps its
//! bodies in step with the world's [`TeamState`]: each step starts from its own bodies (which
//! hold the state it wrote last) and writes the state back from them.

use nalgebra::DVector;
use rapier3d_f64::prelude::*;

use super::Engine;
use super::grasp::{separation, wrench_from_impulses};
use super::robot::{self, RobotBodies};
use crate::math::glam::{pose_from_na, pose_to_na, vec_from_na, vec_to_na};
use crate::math::{Iso3, Vec3};
use crate::team::{JointWrench, RobotId, TeamModel, TeamState};

pub struct RapierEngine {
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
    gravity: Vec3,
    /// Per robot, its bodies and multibody.
    pub robots: Vec<RobotBodies>,
    pub grasps: Vec<ImpulseJointHandle>,
    pub object: RigidBodyHandle,
    substeps: usize,
    implicit_coriolis: bool,
    /// Per grasp, the joint's two world frames before the step: kept between steps so that a
    /// step allocates nothing.
    frames: Vec<(Pose, Pose)>,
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

impl RapierEngine {
    /// The rapier bodies of a team at `initial`: the object at `initial.x_wo`, each robot at its
    /// placement and initial joints, its tool welded to the object where it is.
    pub fn new(team: &TeamModel, initial: &TeamState, solver: Solver) -> RapierEngine {
        let params = IntegrationParameters {
            dt: solver.dt_s,
            num_solver_iterations: solver.substeps,
            num_internal_pgs_iterations: solver.pgs_iterations,
            // No colliders exist (bodies interact through joints only), so continuous
            // collision detection can never act; 0 skips its per-body bookkeeping.
            max_ccd_substeps: 0,
            symmetric_generic_joint_sweeps: solver.symmetric_joint_sweeps,
            exact_star_joint_solve: solver.exact_grasp_solve,
            ..IntegrationParameters::default()
        };
        let mut engine = RapierEngine {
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
            gravity: team.gravity,
            robots: vec![],
            grasps: vec![],
            object: RigidBodyHandle::invalid(),
            substeps: solver.substeps,
            implicit_coriolis: solver.implicit_coriolis,
            frames: vec![],
        };
        engine.insert_object(team, &initial.x_wo);
        for i in 0..team.robots() {
            engine.insert_grasped_robot(team, i, initial.q[i].as_slice());
        }
        engine
    }

    /// The object: a free body with the cylinder's mass properties, at `x_wo`.
    fn insert_object(&mut self, team: &TeamModel, x_wo: &Iso3) {
        let spec = &team.object;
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
    fn insert_grasped_robot(&mut self, t: &TeamModel, i: usize, q0: &[f64]) {
        let rb = robot::insert_robot(
            t.model(i),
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
        let ee = rb.links[t.ee_body(i)];
        let jh = self.impulse_joints.insert(ee, self.object, joint, true);
        self.grasps.push(jh);
        self.robots.push(rb);
    }

    /// Clears last step's user forces on every body.
    fn clear_forces(&mut self) {
        for (_, rb) in self.bodies.iter_mut() {
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
    }

    /// Applies robot `i`'s joint torques `tau` (model order, already saturated).
    fn apply_torques(&mut self, team: &TeamModel, robot: impl Into<RobotId>, tau: &DVector<f64>) {
        let i = robot.into().0;
        self.robots[i].apply_torques(tau, &mut self.bodies, &team.model(i).joints);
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

    /// One rapier step of the bodies as they are, with the forces applied so far; what each
    /// grasp applied on the object into `wrenches`.
    fn step_bodies(&mut self, wrenches: &mut Vec<JointWrench>) {
        let mut frames = std::mem::take(&mut self.frames);
        self.grasp_frames_into(&mut frames);
        self.pipeline.step(
            vec_from_na(&self.gravity),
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
        let h_sub = self.params.dt / self.substeps as f64;
        wrenches.clear();
        wrenches.extend(self.grasps.iter().zip(&frames).map(|(&h, (f1, f2))| {
            let imp = self.impulse_joints.get(h).expect("grasp joint").impulses;
            wrench_from_impulses(&imp, f1, f2, h_sub)
        }));
        self.frames = frames;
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

    /// The chain's state as rapier's bodies hold it, into `out` (sized for the team).
    fn state_into(&self, out: &mut TeamState) {
        for (i, r) in self.robots.iter().enumerate() {
            let mb = self
                .multibody_joints
                .get_multibody(r.multibody)
                .expect("robot multibody");
            r.joint_state_into(mb, &mut out.q[i], &mut out.qd[i]);
        }
        out.x_wo = self.object_pose();
        (out.v_o, out.w_o) = self.object_velocity();
    }

    /// The chain's state as rapier's bodies hold it.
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

    /// World poses of robot `i`'s links as rapier holds them (model order).
    pub fn link_poses(&self, robot: impl Into<RobotId>) -> Vec<Iso3> {
        let i = robot.into().0;
        self.robots[i].link_poses(&self.bodies)
    }

    /// Joint state of robot `i` (q, q̇) as rapier holds it.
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

    /// Writes a chain state into the rapier bodies (a test's state): the coordinates and the
    /// links' poses, not rapier's body Jacobians, which only rapier's own step reads (and
    /// recomputes first after this, see patches/README.md).
    pub fn set_state(&mut self, state: &TeamState) {
        for i in 0..self.robots.len() {
            self.write_joint_state(
                RobotId(i),
                state.q[i].as_slice(),
                state.qd[i].as_slice(),
                false,
            );
        }
        let rb = &mut self.bodies[self.object];
        rb.set_position(pose_from_na(&state.x_wo), true);
        rb.set_linvel(vec_from_na(&state.v_o), true);
        rb.set_angvel(vec_from_na(&state.w_o), true);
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

    /// [`RapierEngine::set_joint_state`]; with `jacobians = false` rapier's body Jacobians are
    /// left stale (its next step recomputes them).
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

impl Engine for RapierEngine {
    fn step(
        &mut self,
        team: &TeamModel,
        chain: &mut TeamState,
        torques: &[DVector<f64>],
        f_h: &Vec3,
        p_h: &Vec3,
        wrenches: &mut Vec<JointWrench>,
    ) {
        self.clear_forces();
        for (i, tau) in torques.iter().enumerate() {
            self.apply_torques(team, i, tau);
        }
        self.bodies[self.object].add_force_at_point(vec_from_na(f_h), vec_from_na(p_h), true);
        self.step_bodies(wrenches);
        self.state_into(chain);
    }

    fn separations(&self, _: &TeamModel, _: &TeamState, out: &mut Vec<(f64, f64)>) {
        out.clear();
        out.extend(self.grasps.iter().map(|&h| {
            let j = self.impulse_joints.get(h).expect("grasp joint");
            separation(
                &(*self.bodies[j.body1()].position() * j.data.local_frame1),
                &(*self.bodies[j.body2()].position() * j.data.local_frame2),
            )
        }));
    }
}
