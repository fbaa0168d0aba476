//! The simulated world in rapier (f64): robots as multibodies, the object as a free body, one
//! fixed impulse joint per grasp, the scripted human, and each robot's sensors.
//!
//! The world holds the *true* models; agents only get [`LocalSensors`] and their own
//! [`RobotSetup`].

pub mod grasp;
/// The scripted human lives in the model layer (the leader's oracle reads it too).
pub use crate::model::human;
pub mod placement;
pub mod robot;

use nalgebra::DVector;
use rapier3d_f64::prelude::*;

use crate::control::agent::{LocalSensors, ObjectModel, RobotSetup};
use crate::control::graph::{Graph, RobotId};
use crate::math::glam::{pose_from_na, pose_to_na, vec_from_na, vec_to_na};
use crate::math::{Iso3, Mat3, Vec3, Vec6, pose_xyz_rpy, stack};
use crate::model::Model;
use crate::scene::{BUILTIN_URDF, BUILTIN_URDF_NAME, Scene, SceneError};
use grasp::{JointWrench, separation, wrench_from_impulses};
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

/// The object's geometry and mass.
#[derive(Clone, Debug)]
pub struct ObjectSpec {
    pub mass_kg: f64,
    /// About the COM, object axes [kg·m²].
    pub inertia: Mat3,
    /// Human grasp point Σ_h in the object frame [m].
    pub human_point: Vec3,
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
    gravity: Vec3,
    /// The true robot model (same URDF for all robots).
    pub model: Model,
    pub robots: Vec<RobotBodies>,
    pub grasps: Vec<ImpulseJointHandle>,
    pub object: RigidBodyHandle,
    pub object_spec: ObjectSpec,
    pub human: HumanModel,
    /// Root placements (world ← root).
    pub placements: Vec<Iso3>,
    /// Per grasp: the grasp frame in the end-effector body (X_EG) and in the object (X_OG).
    pub grasp_frames: Vec<(Iso3, Iso3)>,
    /// Index of the body carrying the grasp.
    pub ee_body: usize,
    /// Viscous joint friction [N·m·s/rad or N·s/m].
    pub joint_friction: f64,
    pub truth: Truth,
    pub tick: u64,
    pub dt: f64,
    substeps: usize,
    /// `physics.engine = "analytic"`: the Udwadia–Kalaba integrator steps the chain and its
    /// state is written back into the rapier bodies, which then only hold the state (so sensors,
    /// recording and checks are the same code for both engines).
    analytic: Option<Box<crate::analytic::integrator::AnalyticSim>>,
    /// Joint torques applied this tick, per robot (what the analytic engine integrates).
    applied_torques: Vec<DVector<f64>>,
}

/// Loads the robot model a scene names.
pub fn load_model(scene: &Scene) -> Result<Model, SceneError> {
    let result = if scene.team.urdf.is_empty() {
        Model::from_urdf_str(BUILTIN_URDF, BUILTIN_URDF_NAME)
    } else {
        Model::from_urdf_file(&scene.base_dir.join(&scene.team.urdf))
    };
    result.map_err(|e| SceneError::new(&scene.source, "team.urdf", e.to_string()))
}

/// Inertia of a solid cylinder about its COM, axis along z [kg·m²].
pub fn cylinder_inertia(m: f64, r: f64, h: f64) -> Mat3 {
    let ixx = m * (3.0 * r * r + h * h) / 12.0;
    Mat3::from_diagonal(&Vec3::new(ixx, ixx, 0.5 * m * r * r))
}

/// The robot's tool: the body that carries the grasp frame, and the grasp frame in it.
fn tool_frame(scene: &Scene, model: &Model) -> Result<(usize, Iso3), SceneError> {
    let file = &scene.source;
    let tool = model.frame_id(&scene.team.tool_frame).ok_or_else(|| {
        SceneError::new(
            file,
            "team.tool_frame",
            format!(
                "the URDF has no link named {:?}; links: {:?}",
                scene.team.tool_frame,
                model
                    .frames
                    .iter()
                    .map(|f| f.name.as_str())
                    .collect::<Vec<_>>()
            ),
        )
    })?;
    let Some(ee_body) = model.frames[tool].body else {
        return Err(SceneError::new(
            file,
            "team.tool_frame",
            "the tool frame does not move with any joint",
        ));
    };
    Ok((ee_body, model.frames[tool].x_bf))
}

/// The per-joint vectors of the scene have one value per joint of the URDF.
fn check_joint_vectors(scene: &Scene, model: &Model) -> Result<(), SceneError> {
    let n = model.ndof();
    for (key, v) in [
        ("team.ik_seed", scene.team.ik_seed.len()),
        ("gains.hold.kp", scene.gains.hold.kp.len()),
        ("gains.hold.kd", scene.gains.hold.kd.len()),
    ] {
        if v != n {
            return Err(SceneError::new(
                &scene.source,
                key,
                format!(
                    "expected {n} values (one per joint of the URDF: {:?}), found {v}",
                    model
                        .joints
                        .iter()
                        .map(|j| j.name.as_str())
                        .collect::<Vec<_>>()
                ),
            ));
        }
    }
    Ok(())
}

/// Measured (docs/limits.md): rapier's PGS diverges within 0.5 s for the 5 kg object with
/// N = 8…12 robots of 410 kg; 5·N/3 kg is stable. A warning, not an error.
fn warn_light_object(scene: &Scene) {
    let (n, m) = (scene.team.n, scene.object.mass_kg);
    if n >= 8 && m / (n as f64) < 1.6 {
        tracing::warn!(
            "{}: {n} robots on a {m} kg object: rapier's joint solver is known to diverge below \
             about 1.6 kg of object per grasp with this many robots (try object.mass_kg = {:.0})",
            scene.source,
            5.0 * n as f64 / 3.0
        );
    }
}

impl World {
    /// Builds the world of a scene and what each robot knows of it. Fails (naming the scene
    /// key) when a robot cannot reach its grasp from where it stands.
    pub fn build(scene: &Scene) -> Result<(World, Vec<RobotSetup>), SceneError> {
        let model = load_model(scene)?;
        let (ee_body, x_eg) = tool_frame(scene, &model)?;
        check_joint_vectors(scene, &model)?;
        warn_light_object(scene);
        let o = &scene.object;
        let x_wo = pose_xyz_rpy(o.position_m, o.rpy_rad);
        let placements = placement::place_robots(scene, &model, ee_body, &x_eg, &x_wo)?;
        let mut world = World::empty(scene, model, ee_body);
        world.insert_object(&x_wo);
        for p in &placements {
            world.insert_grasped_robot(p, &x_eg);
        }
        world.truth = Truth {
            grasp_wrenches: vec![Vec6::zeros(); world.robots.len()],
            separations: vec![(0.0, 0.0); world.robots.len()],
            ..Truth::default()
        };
        world.applied_torques = vec![DVector::zeros(world.model.ndof()); world.robots.len()];
        if scene.physics.engine == crate::scene::Engine::Analytic {
            use crate::analytic::{ChainModel, ChainState, integrator::AnalyticSim};
            world.analytic = Some(Box::new(AnalyticSim::new(
                ChainModel::from_world(&world),
                ChainState::from_world(&world),
                world.dt,
            )));
        }
        let setups = world.robot_setups(scene, &placements)?;
        Ok((world, setups))
    }

    /// A world without bodies: the solver's settings, the true models, no robots yet.
    fn empty(scene: &Scene, model: Model, ee_body: usize) -> World {
        let o = &scene.object;
        let params = IntegrationParameters {
            dt: scene.physics.dt_s,
            num_solver_iterations: scene.physics.substeps,
            num_internal_pgs_iterations: scene.physics.pgs_iterations,
            ..IntegrationParameters::default()
        };
        World {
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
            gravity: model.gravity,
            model,
            robots: vec![],
            grasps: vec![],
            object: RigidBodyHandle::invalid(),
            object_spec: ObjectSpec {
                mass_kg: o.mass_kg,
                inertia: cylinder_inertia(o.mass_kg, o.radius_m, o.height_m),
                human_point: Vec3::from(scene.human.grasp_point_m),
            },
            human: HumanModel {
                spec: scene.human.clone(),
            },
            placements: vec![],
            grasp_frames: vec![],
            ee_body,
            joint_friction: scene.physics.joint_friction,
            truth: Truth::default(),
            tick: 0,
            dt: scene.physics.dt_s,
            substeps: scene.physics.substeps,
            analytic: None,
            applied_torques: vec![],
        }
    }

    /// The object: a free body with the cylinder's mass properties, at `x_wo`.
    fn insert_object(&mut self, x_wo: &Iso3) {
        let i_o = &self.object_spec.inertia;
        let obj_mp = MassProperties::new(
            rapier3d_f64::math::Vector::ZERO,
            self.object_spec.mass_kg,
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

    /// A robot at its placement, its tool frame welded to the object where it is now.
    fn insert_grasped_robot(&mut self, p: &placement::Placement, x_eg: &Iso3) {
        let rb = robot::insert_robot(
            &self.model,
            &p.x_wr,
            &p.q0,
            self.joint_friction,
            &mut self.bodies,
            &self.colliders,
            &mut self.multibody_joints,
        );
        let joint = FixedJointBuilder::new()
            .local_frame1(pose_from_na(x_eg))
            .local_frame2(pose_from_na(&p.x_og))
            .build();
        let ee = rb.links[self.ee_body];
        let jh = self.impulse_joints.insert(ee, self.object, joint, true);
        self.grasps.push(jh);
        self.grasp_frames.push((*x_eg, p.x_og));
        self.robots.push(rb);
        self.placements.push(p.x_wr);
    }

    /// What each robot is given before the run: its id, its neighbours, its own model and the
    /// object's, its placement and initial configuration.
    fn robot_setups(
        &self,
        scene: &Scene,
        placements: &[placement::Placement],
    ) -> Result<Vec<RobotSetup>, SceneError> {
        let leader = scene.team.leader - 1;
        let graph = Graph::from_spec(&scene.graph, scene.team.n, leader)
            .map_err(|(k, m)| SceneError::new(&scene.source, k, m))?;
        // The relay's horizon: the farthest robot's hops times each hop's ticks.
        let farthest = graph
            .hops_from(leader)
            .into_iter()
            .filter(|&h| h != usize::MAX)
            .max()
            .unwrap_or(0);
        let reference_horizon_ticks = (farthest * (scene.graph.delay_ticks + 1)) as u64;
        let spec = &self.object_spec;
        let x_oh = Iso3::translation(spec.human_point.x, spec.human_point.y, spec.human_point.z);
        Ok(placements
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let (x_eg, x_og) = self.grasp_frames[k];
                RobotSetup {
                    id: RobotId(k),
                    team_size: scene.team.n,
                    is_leader: k == leader,
                    leader: RobotId(leader),
                    neighbours: graph.neighbours[k].iter().map(|&j| RobotId(j)).collect(),
                    reference_horizon_ticks,
                    model: self.model.clone(),
                    x_wr: p.x_wr,
                    ee_body: self.ee_body,
                    x_eh: x_eg * x_og.inverse() * x_oh,
                    joint_friction: self.joint_friction,
                    q_initial: p.q0.clone(),
                    object: ObjectModel {
                        mass_kg: spec.mass_kg,
                        inertia: spec.inertia,
                        com_in_h: -spec.human_point,
                    },
                    gravity: self.model.gravity,
                    dt_s: self.dt,
                }
            })
            .collect())
    }

    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Robot `i`'s own sensors at the current tick.
    pub fn sense(&self, robot: impl Into<RobotId>) -> LocalSensors {
        let i = robot.into().0;
        let (q, qd) = self.robots[i].joint_state(&self.multibody_joints);
        LocalSensors {
            tick: self.tick,
            time_s: self.time_s(),
            q,
            qd,
            grasp_wrench: self.truth.grasp_wrenches[i],
        }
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
        for (t, j) in tau.iter_mut().zip(&self.model.joints) {
            if t.abs() > j.effort {
                *t = t.clamp(-j.effort, j.effort);
                saturated += 1;
            }
        }
        let parents: Vec<Option<usize>> = self.model.joints.iter().map(|j| j.parent).collect();
        self.robots[i].apply_torques(tau, &mut self.bodies, &parents);
        self.applied_torques[i].copy_from(tau);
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
        let p = x * nalgebra::Point3::from(self.object_spec.human_point);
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

    /// Joint frames (f1, f2) of every grasp at the current poses.
    fn grasp_frames(&self) -> Vec<(rapier3d_f64::math::Pose, rapier3d_f64::math::Pose)> {
        self.grasps
            .iter()
            .map(|&h| {
                let j = self.impulse_joints.get(h).expect("grasp joint");
                (
                    *self.bodies[j.body1()].position() * j.data.local_frame1,
                    *self.bodies[j.body2()].position() * j.data.local_frame2,
                )
            })
            .collect()
    }

    /// World positions of the grasp points (the object-side joint frames) [m].
    pub fn grasp_points_world(&self) -> Vec<Vec3> {
        self.grasp_frames()
            .iter()
            .map(|(_, f2)| vec_to_na(f2.translation))
            .collect()
    }

    /// One physics step; updates the grasp-wrench sensors and the truth, then checks that the
    /// state is finite.
    pub fn step(&mut self) -> Result<(), NonFinite> {
        let frames = self.grasp_frames();
        let (v0, w0) = self.object_velocity();
        let x0 = self.object_pose();
        let com0 = x0.translation.vector;
        let (p_h0, _) = self.human_point();
        if self.analytic.is_some() {
            return self.step_analytic(&p_h0, com0, (v0, w0), &x0);
        }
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
        self.tick += 1;
        let h_sub = self.dt / self.substeps as f64;
        let wrenches: Vec<JointWrench> = self
            .grasps
            .iter()
            .zip(&frames)
            .map(|(&h, (f1, f2))| {
                let imp = self.impulse_joints.get(h).expect("grasp joint").impulses;
                wrench_from_impulses(&imp, f1, f2, h_sub)
            })
            .collect();
        self.truth.grasp_wrenches = wrenches.iter().map(|w| w.about(&p_h0)).collect();
        self.truth.separations = self
            .grasp_frames()
            .iter()
            .map(|(a, b)| separation(a, b))
            .collect();
        // Newton–Euler on the object over the step, at its COM.
        let (v1, w1) = self.object_velocity();
        let m = self.object_spec.mass_kg;
        let r = x0.rotation.to_rotation_matrix().into_inner();
        let i_w = r * self.object_spec.inertia * r.transpose();
        let mut applied = stack(&(m * self.gravity), &Vec3::zeros());
        for w in &wrenches {
            applied += w.about(&com0);
        }
        applied += crate::math::transport_wrench(&self.truth.human_wrench, &p_h0, &com0);
        let inertial = stack(
            &(m * (v1 - v0) / self.dt),
            &(i_w * (w1 - w0) / self.dt + w0.cross(&(i_w * w0))),
        );
        self.truth.newton_residual = inertial - applied;
        self.check_finite()
    }

    /// The analytic engine's step: integrate, write the state back, fill the truth.
    fn step_analytic(
        &mut self,
        p_h0: &Vec3,
        com0: Vec3,
        (v0, w0): (Vec3, Vec3),
        x0: &Iso3,
    ) -> Result<(), NonFinite> {
        let f_h = self.truth.human_wrench.fixed_rows::<3>(0).into_owned();
        let sim = self.analytic.as_mut().expect("analytic engine");
        let sol = sim.step(&self.applied_torques, &f_h);
        let state = sim.state.clone();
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
        for i in 0..self.robots.len() {
            self.set_joint_state(i, state.q[i].as_slice(), state.qd[i].as_slice());
        }
        self.set_object_state(&state.x_wo, &state.v_o, &state.w_o);
        self.truth.grasp_wrenches = sol.wrenches_at(p_h0);
        self.truth.separations = self
            .grasp_frames()
            .iter()
            .map(|(a, b)| separation(a, b))
            .collect();
        let m = self.object_spec.mass_kg;
        let r = x0.rotation.to_rotation_matrix().into_inner();
        let i_w = r * self.object_spec.inertia * r.transpose();
        let mut applied = stack(&(m * self.gravity), &Vec3::zeros());
        for g in &sol.grasp {
            applied += g.about(&com0);
        }
        applied += crate::math::transport_wrench(&self.truth.human_wrench, p_h0, &com0);
        let (v1, w1) = (state.v_o, state.w_o);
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
            for (k, j) in self.model.joints.iter().enumerate() {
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

    /// Sets the object's pose and COM twist (tests).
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

    /// Sets the joint state of robot `i` (tests).
    pub fn set_joint_state(&mut self, i: usize, q: &[f64], qd: &[f64]) {
        let rb = &self.robots[i];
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
        mb.forward_kinematics(&self.bodies, false);
        mb.update_rigid_bodies(&mut self.bodies, true);
    }

    /// The rapier gravity vector the world uses.
    pub fn gravity(&self) -> Vec3 {
        self.gravity
    }
}
