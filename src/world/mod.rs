//! The simulated world, split by role (as MuJoCo splits mjModel from mjData and Drake a System
//! from its Context):
//!
//! - [`WorldModel`], the truth that does not change: the closed chain ([`TeamModel`]: robots,
//!   placements, grasps, object, friction, gravity), the scripted human and the step;
//! - [`State`], one engine-neutral state: every robot's joints, the object's pose and twist,
//!   the tick, and what the last step's grasps and human applied;
//! - an [`Engine`] that advances the state by one step: rapier ([`rapier::RapierEngine`]:
//!   multibodies, a free object, one fixed impulse joint per grasp) or the analytic closed
//!   chain ([`crate::analytic::integrator::AnalyticSim`]).
//!
//! Agents only get [`LocalSensors`], read from the state. The [`Truth`] that diagnostics read
//! (the grasps' separations, the object's Newton–Euler residual) is computed on request, by
//! [`World::truth_into`], from what the last step kept.

mod analytic;
pub mod grasp;
/// The scripted human lives in the model layer (the leader's oracle reads it too).
pub use crate::model::human;
pub mod rapier;
pub mod robot;

use nalgebra::DVector;

use crate::math::{Iso3, Vec3, Vec6, stack};
use crate::model::kinematics::body_poses;
pub use crate::team::ObjectSpec;
use crate::team::{JointWrench, LocalSensors, RobotId, TeamModel, TeamState};
use human::HumanModel;
pub use rapier::{RapierEngine, Solver};

/// A run that went numerically wrong: where and when.
#[derive(Debug, thiserror::Error)]
#[error("non-finite {quantity} at tick {tick} (t = {time_s:.3} s)")]
pub struct NonFinite {
    pub tick: u64,
    pub time_s: f64,
    pub quantity: String,
}

/// The true world that does not change during a run (read-only once built).
#[derive(Clone, Debug)]
pub struct WorldModel {
    /// The true closed chain: robot model, placements, grasp frames, object, friction, gravity.
    pub team: TeamModel,
    pub human: HumanModel,
    /// The step [s].
    pub dt: f64,
}

impl WorldModel {
    /// Saturates robot `i`'s `tau` (n) at its URDF's effort limits in place; returns how many
    /// joints saturated.
    pub fn saturate(&self, i: usize, tau: &mut DVector<f64>) -> usize {
        let mut saturated = 0;
        for (t, j) in tau.iter_mut().zip(&self.team.model(i).joints) {
            if t.abs() > j.effort {
                *t = t.clamp(-j.effort, j.effort);
                saturated += 1;
            }
        }
        saturated
    }

    /// Σ_h of the object in `chain`: position [m] and velocity [m/s], world.
    pub fn human_point(&self, chain: &TeamState) -> (Vec3, Vec3) {
        let x = &chain.x_wo;
        let p = x * nalgebra::Point3::from(self.team.object.human_point);
        (
            p.coords,
            chain.v_o + chain.w_o.cross(&(p.coords - x.translation.vector)),
        )
    }
}

/// The engine-neutral state of the world.
#[derive(Clone, Debug)]
pub struct State {
    /// Steps taken (the time is `tick · dt`).
    pub tick: u64,
    /// Every robot's q and q̇ (model order), the object's pose and COM twist (world).
    pub chain: TeamState,
    /// Per robot, the wrench its grasp applied on the object during the last step, about Σ_h
    /// at that step's start, world [N; N·m]: what its wrist sensor reads.
    pub grasp_wrenches: Vec<Vec6>,
    /// The human wrench of the current step (set by [`World::apply_human`]), at Σ_h, world
    /// [N; N·m].
    pub human_wrench: Vec6,
}

/// What advances a [`State`] by one step.
pub trait Engine: Send {
    /// One step of `dt` from `chain` with the (saturated) joint torques `torques` (per robot,
    /// n) and the human force `f_h` (world, [N]) at Σ_h, which is at `p_h` at the step's start
    /// (world, [m]): `chain` after it and, per grasp, what the grasp applied on the object
    /// during it. A non-finite result is the world's to find.
    fn step(
        &mut self,
        team: &TeamModel,
        chain: &mut TeamState,
        torques: &[DVector<f64>],
        f_h: &Vec3,
        p_h: &Vec3,
        wrenches: &mut Vec<JointWrench>,
    );

    /// Per grasp, (position [m], angle [rad]) between the grasp's frame on the robot and the
    /// one on the object, in the engine's own kinematics of `chain`, into `out`.
    fn separations(&self, team: &TeamModel, chain: &TeamState, out: &mut Vec<(f64, f64)>);
}

/// Ground truth of the last step, for diagnostics and tests (never given to agents).
#[derive(Clone, Debug, Default)]
pub struct Truth {
    /// Per grasp: (position [m], angle [rad]) between the joint frames after the step.
    pub separations: Vec<(f64, f64)>,
    /// Newton–Euler residual on the object at its COM over the step [N; N·m]:
    /// M (v⁺ − v⁻)/dt + [0; ω × Iω] − (Σ grasp wrenches + human + gravity).
    pub newton_residual: Vec6,
}

/// What the last step started from and what its grasps applied: the truth is computed from it.
#[derive(Clone, Debug, Default)]
struct LastStep {
    /// The object's pose, COM velocity and angular velocity before the step (world).
    x0: Iso3,
    v0: Vec3,
    w0: Vec3,
    /// The human wrench of the step at Σ_h before it.
    human_wrench: Vec6,
    p_h0: Vec3,
    /// What each grasp applied on the object during the step.
    wrenches: Vec<JointWrench>,
}

/// The model, the state and the engine that advances it.
pub struct World {
    model: WorldModel,
    state: State,
    engine: Box<dyn Engine>,
    last: LastStep,
}

impl World {
    /// The world of `model` at `initial`, advanced by `engine` (built at the same state).
    pub fn new(model: WorldModel, initial: TeamState, engine: Box<dyn Engine>) -> World {
        let n = model.team.robots();
        World {
            state: State {
                tick: 0,
                chain: initial,
                grasp_wrenches: vec![Vec6::zeros(); n],
                human_wrench: Vec6::zeros(),
            },
            last: LastStep::default(),
            model,
            engine,
        }
    }

    pub fn model(&self) -> &WorldModel {
        &self.model
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    /// Team size N.
    pub fn robots(&self) -> usize {
        self.state.chain.q.len()
    }

    pub fn tick(&self) -> u64 {
        self.state.tick
    }

    pub fn time_s(&self) -> f64 {
        self.state.tick as f64 * self.model.dt
    }

    /// Robot `i`'s own sensors at the current tick.
    pub fn sense(&self, robot: impl Into<RobotId>) -> LocalSensors {
        let robot = robot.into();
        let n = self.model.team.model(robot.0).ndof();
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
        s.q.copy_from(&self.state.chain.q[i]);
        s.qd.copy_from(&self.state.chain.qd[i]);
        s.tick = self.state.tick;
        s.time_s = self.time_s();
        s.grasp_wrench = self.state.grasp_wrenches[i];
    }

    /// Object pose (world ← object).
    pub fn object_pose(&self) -> Iso3 {
        self.state.chain.x_wo
    }

    /// Object COM velocity and angular velocity, world.
    pub fn object_velocity(&self) -> (Vec3, Vec3) {
        (self.state.chain.v_o, self.state.chain.w_o)
    }

    /// Human grasp point Σ_h: position and velocity, world.
    pub fn human_point(&self) -> (Vec3, Vec3) {
        self.model.human_point(&self.state.chain)
    }

    /// The scripted human force at its grasp point for this tick, into the state.
    pub fn apply_human(&mut self) {
        let (p, v) = self.human_point();
        let f = self.model.human.force(self.time_s(), &p, &v);
        self.state.human_wrench = stack(&f, &Vec3::zeros());
    }

    /// One step of the engine with the (saturated) `torques` and this tick's human force;
    /// then the grasp-wrench sensors, and the check that the state is finite.
    pub fn step(&mut self, torques: &[DVector<f64>]) -> Result<(), NonFinite> {
        let chain = &self.state.chain;
        let p_h0 = self.human_point().0;
        self.last.x0 = chain.x_wo;
        self.last.v0 = chain.v_o;
        self.last.w0 = chain.w_o;
        self.last.p_h0 = p_h0;
        self.last.human_wrench = self.state.human_wrench;
        let f_h = self.state.human_wrench.fixed_rows::<3>(0).into_owned();
        self.engine.step(
            &self.model.team,
            &mut self.state.chain,
            torques,
            &f_h,
            &p_h0,
            &mut self.last.wrenches,
        );
        self.state.tick += 1;
        self.state.grasp_wrenches.clear();
        self.state
            .grasp_wrenches
            .extend(self.last.wrenches.iter().map(|w| w.about(&p_h0)));
        self.check_finite()
    }

    /// The truth of the last step into `out`: the grasps' separations after it and the
    /// object's Newton–Euler residual at its COM over it.
    pub fn truth_into(&self, out: &mut Truth) {
        let LastStep {
            x0,
            v0,
            w0,
            human_wrench,
            p_h0,
            wrenches,
        } = &self.last;
        let team = &self.model.team;
        self.engine
            .separations(team, &self.state.chain, &mut out.separations);
        if wrenches.is_empty() {
            // Before the first step: nothing applied yet.
            out.newton_residual = Vec6::zeros();
            return;
        }
        let com0 = x0.translation.vector;
        let (v1, w1) = self.object_velocity();
        let spec = &team.object;
        let m = spec.mass_kg;
        let r = x0.rotation.to_rotation_matrix().into_inner();
        let i_w = r * spec.inertia * r.transpose();
        let mut applied = stack(&(m * team.gravity), &Vec3::zeros());
        for w in wrenches {
            applied += w.about(&com0);
        }
        applied += crate::math::transport_wrench(human_wrench, p_h0, &com0);
        let dt = self.model.dt;
        let inertial = stack(
            &(m * (v1 - v0) / dt),
            &(i_w * (w1 - w0) / dt + w0.cross(&(i_w * w0))),
        );
        out.newton_residual = inertial - applied;
    }

    /// [`World::truth_into`] into a new value.
    pub fn truth(&self) -> Truth {
        let mut t = Truth::default();
        self.truth_into(&mut t);
        t
    }

    fn check_finite(&self) -> Result<(), NonFinite> {
        let fail = |quantity: String| NonFinite {
            tick: self.state.tick,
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
        let chain = &self.state.chain;
        for (i, (q, qd)) in chain.q.iter().zip(&chain.qd).enumerate() {
            for (k, j) in self.model.team.model(i).joints.iter().enumerate() {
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
            if !self.state.grasp_wrenches[i].iter().all(|c| c.is_finite()) {
                return Err(fail(format!("grasp wrench of robot {}", i + 1)));
            }
        }
        Ok(())
    }

    /// World poses of robot `i`'s links (model order), by the model's forward kinematics.
    pub fn link_poses(&self, robot: impl Into<RobotId>) -> Vec<Iso3> {
        let i = robot.into().0;
        let team = &self.model.team;
        body_poses(
            team.model(i),
            &team.placements[i],
            self.state.chain.q[i].as_slice(),
        )
    }

    /// World positions of the grasp points (the object-side grasp frames) [m].
    pub fn grasp_points_world(&self) -> Vec<Vec3> {
        let x = &self.state.chain.x_wo;
        self.model
            .team
            .grasp_frames
            .iter()
            .map(|(_, x_og)| (x * x_og).translation.vector)
            .collect()
    }
}
