//! The centralized baseline (`team.law = "centralized"`): one controller that reads every
//! robot's sensors and knows the true models of the robots and the object and the human's
//! wrench exactly. No distributed law can know more: it is the upper bound `comanip
//! baselines` measures the paper's law against (docs/controllers.md).
//!
//! Its desired motion χ_d = [x_d, ẋ_d, ẍ_d] of Σ_h is the paper's upper layer fed with the
//! truth: the leader's shared control (8)–(25) with the exact human wrench and the exact state
//! of Σ_h (or x_r,d with `team.leader_layer = "reference"`), with no observer or message in
//! between. It tracks it by computed torque with an internal-force projection, at Σ_h:
//!
//!   a = ẍ_d + K_d (ẋ_d − ẋ) + K_p (x_d − x)          the desired acceleration of Σ_h,
//!   w = M_o a + b_o − h_h                            what the robots must apply together,
//!   h_i = G⁺ w = w / N                               each robot's share, no internal wrench,
//!   τ_i = RNEA_i(q_i, q̇_i, q̈_i) + F q̇_i + J_iᵀ h_i,
//!   q̈_i = J_i⁺(a − J̇_i q̇_i) + (I − J_i⁺J_i) q̈₀,  q̈₀ = −d (q̇_i + k₀ (q_i − q_i,home)),
//!
//! with M_o a + b_o the object's Newton–Euler wrench at Σ_h for acceleration a (gravity
//! included), G = [I₆ … I₆] the grasp matrix of wrenches all expressed at Σ_h (so its
//! minimum-norm inverse splits w equally), J⁺ = Jᵀ(JJᵀ)⁻¹ and q_i,home the initial joints.
//! With exact models the closed chain then moves as a and every grasp applies h_i: the
//! internal wrench is zero up to the physics' own error. The redundancy is resolved as the
//! adaptive law resolves it (kinematic pseudo-inverse, posture in the null space): the
//! dynamically consistent inverse M⁻¹Jᵀ(JM⁻¹Jᵀ)⁻¹ leaves the heavy base still and swings the
//! arms, which on the paper's circle drove them past their efforts within 0.5 s.
//!
//! Gains (`[laws.centralized]`): `omega_rad_s`, the natural frequency of the critically damped
//! Σ_h error (K_p = ω², K_d = 2ω; default 10 rad/s), `null_damping` d [1/s] of the arms'
//! self-motion (default 20) and `null_posture_gain` k₀ [1/s] (default 2, the adaptive law's).

use nalgebra::DVector;

use super::host::{AgentHost, HostError};
use crate::control::agent::Telemetry;
use crate::control::reference::Reference;
use crate::control::shared_control::SharedControl;
use crate::math::{Quat, Vec3, Vec6, orientation_error, stack};
use crate::model::dynamics;
use crate::model::human::HumanModel;
use crate::model::kinematics::frame_state;
use crate::scene::{LeaderLayer, Scene};
use crate::team::{LocalSensors, TeamModel};

pub struct Centralized {
    team: TeamModel,
    human: HumanModel,
    /// The upper layer on the truth: the shared control, or x_r,d.
    shared: Option<Box<SharedControl>>,
    reference: Reference,
    dt_s: f64,
    k_p: f64,
    k_d: f64,
    null_damping: f64,
    /// k₀ of the posture term and each robot's q_home (its initial joints).
    k_null: f64,
    q_home: Vec<DVector<f64>>,
    leader: usize,
    telemetry: Vec<Telemetry>,
}

impl Centralized {
    /// The controller of `team` (the truth) at its initial joints, with the scene's human,
    /// upper layer and `[laws.centralized]` table; fails naming a wrong key of that table.
    pub fn new(
        scene: &Scene,
        team: &TeamModel,
        q_initial: &[DVector<f64>],
        human: &HumanModel,
        leader: usize,
    ) -> Result<Centralized, String> {
        let empty = toml::Table::new();
        let params = scene
            .laws
            .get(crate::control::laws::CENTRALIZED)
            .unwrap_or(&empty);
        let gains = crate::control::laws::CentralizedGains::from_table(params)?;
        let omega = gains.omega_rad_s;
        let n = team.robots();
        let q0 = &q_initial[0];
        let initial = frame_state(
            team.model(0),
            &team.placements[0],
            q0.as_slice(),
            &vec![0.0; q0.len()],
            Some(team.ee_body(0)),
            &team.x_eh(0),
        )
        .pose;
        let reference = Reference::from_spec(&scene.trajectory, &initial);
        Ok(Centralized {
            team: team.clone(),
            human: human.clone(),
            shared: (scene.team.leader_layer == LeaderLayer::SharedControl).then(|| {
                Box::new(SharedControl::new(
                    &scene.gains.leader,
                    scene.physics.dt_s,
                    crate::setup::belief::human_prior(scene),
                    reference.clone(),
                    crate::math::pose_vector(&initial),
                    crate::setup::belief::oracle(scene).lqt_human,
                ))
            }),
            reference,
            dt_s: scene.physics.dt_s,
            k_p: omega * omega,
            k_d: 2.0 * omega,
            null_damping: gains.null_damping,
            k_null: gains.null_posture_gain,
            q_home: q_initial.to_vec(),
            leader,
            telemetry: vec![Telemetry::default(); n],
        })
    }

    /// The wrench the object needs at Σ_h for acceleration `a` = [p̈_h; ω̇] at pose and twist
    /// of Σ_h: Newton–Euler about its centre of mass, moved to Σ_h, gravity included.
    fn object_wrench(&self, pose: &crate::math::Iso3, twist: &Vec6, a: &Vec6) -> Vec6 {
        let o = &self.team.object;
        let r_wo = pose.rotation.to_rotation_matrix().into_inner();
        let r = pose.rotation * -o.human_point; // Σ_h → centre of mass, world
        let (w, wd) = (twist.fixed_rows::<3>(3), a.fixed_rows::<3>(3));
        let a_com: Vec3 = a.fixed_rows::<3>(0) + wd.cross(&r) + w.cross(&w.cross(&r));
        let force = o.mass_kg * (a_com - self.team.gravity);
        let i_w = r_wo * o.inertia * r_wo.transpose();
        let moment = i_w * wd + w.cross(&(i_w * w)) + r.cross(&force);
        stack(&force, &moment)
    }
}

impl AgentHost for Centralized {
    fn step(
        &mut self,
        sensors: &[LocalSensors],
        torques: &mut [DVector<f64>],
    ) -> Result<(), HostError> {
        let team = &self.team;
        let n = team.robots();
        let frames: Vec<_> = (0..n)
            .map(|i| {
                frame_state(
                    team.model(i),
                    &team.placements[i],
                    sensors[i].q.as_slice(),
                    sensors[i].qd.as_slice(),
                    Some(team.ee_body(i)),
                    &team.x_eh(i),
                )
            })
            .collect();
        // Σ_h as robot 1's chain has it (the grasps are rigid: every chain agrees).
        let (pose, twist) = (frames[0].pose, frames[0].twist);
        let t = sensors[0].time_s;
        let p_h = pose.translation.vector;
        let v_h = twist.fixed_rows::<3>(0).into_owned();
        let human = stack(&self.human.force(t, &p_h, &v_h), &Vec3::zeros());
        let chi = match self.shared.as_mut() {
            Some(sc) => sc.step(t, self.dt_s, &p_h, &v_h, &human),
            None => self.reference.chi(t),
        };
        let rotation_d = Quat::from_scaled_axis(chi[0].fixed_rows::<3>(3).into_owned());
        let error = stack(
            &(chi[0].fixed_rows::<3>(0) - pose.translation.vector),
            &orientation_error(&rotation_d, &pose.rotation),
        );
        let a = chi[2] + self.k_d * (chi[1] - twist) + self.k_p * error;
        let share = (self.object_wrench(&pose, &twist, &a) - human) / n as f64;
        for (i, frame) in frames.iter().enumerate() {
            let model = team.model(i);
            let (q, qd) = (sensors[i].q.as_slice(), &sensors[i].qd);
            let j = &frame.jacobian;
            let fail = |what: &str| {
                HostError(format!(
                    "robot {} at tick {}: the centralized law's {what} is singular",
                    i + 1,
                    sensors[i].tick
                ))
            };
            // q̈ = J⁺(a − J̇q̇) + (I − J⁺J) q̈₀ with J⁺ = Jᵀ(JJᵀ)⁻¹, the adaptive law's
            // redundancy resolution: the base takes its share of the motion and the arm is
            // drawn to its initial posture, q̈₀ = −d (q̇ + k₀ (q − q_home)).
            let jjt = (j * j.transpose())
                .cholesky()
                .ok_or_else(|| fail("Jacobian (J Jᵀ)"))?;
            let posture = (qd + (DVector::from_column_slice(q) - &self.q_home[i]) * self.k_null)
                * -self.null_damping;
            let task = a - frame.jdot_qd - j * &posture;
            let qdd = j.transpose() * jjt.solve(&task) + posture;
            let tau = dynamics::rnea(model, &team.placements[i], q, qd.as_slice(), qdd.as_slice())
                + qd * team.joint_friction
                + j.transpose() * share;
            torques[i].copy_from(&tau);
        }
        let leader = &mut self.telemetry[self.leader];
        leader.chi_v = Some(chi);
        if let Some(sc) = &self.shared {
            leader.leader = Some(sc.telemetry.clone());
            leader.t_confidence = sc.t_confidence;
        }
        Ok(())
    }

    fn telemetry(&self) -> &[Telemetry] {
        &self.telemetry
    }

    fn message_counts(&self) -> (u64, u64) {
        (0, 0)
    }
}
