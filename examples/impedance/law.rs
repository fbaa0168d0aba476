//! A decentralized Cartesian impedance law at each grasp, with gravity compensation and no
//! internal-wrench regulation: the first baseline of `comanip baselines` and the example of a
//! law written outside comanip (docs/controllers.md). It uses only comanip's public API, as a
//! crate of your own would; comanip compiles this same file as `comanip::baselines::impedance`.
//!
//! It keeps the paper's upper layer and replaces its low level. The paper's agent
//! (`RobotAgent`, built with the hold law, whose torques are not used) still estimates the
//! human wrench, runs the leader's shared control and the followers' observer, and sends the
//! paper's messages. Its [`target`](comanip::control::robot_agent::RobotAgent::target), the
//! χ = [x, ẋ, ẍ] the paper's low level would track, is what this law tracks, with a spring and
//! a damper at Σ_h through the robot's own chain:
//!
//!   h = K (x_d − x) + D (ẋ_d − ẋ) + w_i,
//!   τ = ĝ(q) + F̂ q̇ + Jᵀ h − d₀ N_dynᵀ (q̇ + k₀ (q − q₀)),
//!
//! where x is the pose of Σ_h (orientation error by the log map), w_i the robot's share 1/N of
//! the object's weight from its object model, ĝ the gravity of its URDF (as the hold law's:
//! with the seeded estimate the adaptive law starts from, three Smart SiX diverge in 0.39 s at
//! these gains, so the baseline is given the better model), F̂ the scene's joint friction,
//! and the last term holds the arm's self-motion near its initial joints q₀ through the
//! dynamically consistent null-space projector (it causes no motion of Σ_h), with the paper's
//! law's null-space damping d₀ and posture gain k₀ (`gains.null_posture_gain`). Against the paper's adaptive law it has no
//! adaptation, no synchronisation with the neighbours and no internal-wrench integral.
//!
//! Gains (`[laws.impedance]`): `stiffness` and `damping`, six numbers each ([N/m ×3, N·m/rad
//! ×3] and [N·s/m ×3, N·m·s/rad ×3]). Unset: D = (K_s + κ) I₆ and K = (K_s + κ) k_p I₆ with the
//! scene's derived κ and k_p, the paper's law's own velocity gain and position stiffness
//! (docs/robots.md, "Derived gains"), so that the two laws differ in their structure only.

use comanip::control::adaptive::dynamically_consistent_null_torque;
use comanip::control::agent::{Agent, Belief, LocalSensors, Message, Telemetry};
use comanip::control::hold::HoldLaw;
use comanip::control::laws::{self, LawInput};
use comanip::control::robot_agent::{AgentParams, LowLevelLaw, RobotAgent};
use comanip::math::{Quat, Vec6, orientation_error, stack};
use comanip::model::dynamics;
use nalgebra::DVector;

pub struct Impedance {
    belief: Belief,
    /// The paper's agent: its upper layer and messages (its hold torques are not used).
    paper: RobotAgent,
    /// K and D, diagonal, at Σ_h, world axes.
    stiffness: Vec6,
    damping: Vec6,
    /// d₀ [N·m·s/rad] and k₀ [1/s] of the null-space term.
    null_damping: f64,
    posture_gain: f64,
    /// The last step's [`SIGNALS`]: ‖p_d − p‖ [m], ‖K e‖'s force [N], ‖D ė‖'s force [N].
    last: [f64; 3],
}

/// The law's own signals, declared in its telemetry (recorded as
/// `plots/robot_<i>/signals/<name>`): its position error and its spring's and damper's forces.
pub const SIGNALS: [&str; 3] = ["position_error_m", "spring_force_N", "damper_force_N"];

/// Six numbers from `params[key]`, or `default` on every axis when the key is unset.
fn six(params: &toml::Table, key: &str, default: f64) -> Result<Vec6, String> {
    let Some(value) = params.get(key) else {
        return Ok(Vec6::repeat(default));
    };
    let numbers: Option<Vec<f64>> = value
        .as_array()
        .map(|a| a.iter().filter_map(laws::number).collect());
    match numbers {
        Some(v) if v.len() == 6 && v.iter().all(|x| x.is_finite() && *x >= 0.0) => {
            Ok(Vec6::from_column_slice(&v))
        }
        _ => Err(format!(
            "`{key}`: expected six finite numbers ≥ 0 (x, y, z, then about x, y, z), found {value}"
        )),
    }
}

impl Impedance {
    /// The law of the robot `input.belief` describes; fails naming a wrong `[laws.impedance]`
    /// key.
    pub fn new(input: &LawInput) -> Result<Impedance, String> {
        if let Some(key) = input
            .params
            .keys()
            .find(|k| *k != "stiffness" && *k != "damping")
        {
            return Err(format!(
                "unknown key `{key}`, expected `stiffness` or `damping`"
            ));
        }
        let g = input.gains;
        let d = g.k_s + g.kappa;
        let upper = AgentParams {
            low_level: LowLevelLaw::Hold,
            ..input.paper.clone()
        };
        Ok(Impedance {
            paper: RobotAgent::new(&upper, input.belief.clone(), input.oracle.clone()),
            stiffness: six(input.params, "stiffness", d * g.k_p)?,
            damping: six(input.params, "damping", d)?,
            null_damping: g.null_damping,
            posture_gain: input.paper.adaptive.null_posture_gain,
            belief: input.belief.clone(),
            last: [0.0; 3],
        })
    }
}

impl Agent for Impedance {
    fn step(
        &mut self,
        sensors: &LocalSensors,
        inbox: &[Message],
        torques: &mut DVector<f64>,
    ) -> Message {
        let message = self.paper.step(sensors, inbox, torques);
        let target = self.paper.target();
        let b = &self.belief;
        let (q, qd) = (sensors.q.as_slice(), sensors.qd.as_slice());
        let frame = b.operational_frame(q, qd);
        let position = target[0].fixed_rows::<3>(0) - frame.pose.translation.vector;
        let rotation_d = Quat::from_scaled_axis(target[0].fixed_rows::<3>(3).into_owned());
        let error = stack(
            &position,
            &orientation_error(&rotation_d, &frame.pose.rotation),
        );
        let spring = self.stiffness.component_mul(&error);
        let damper = self.damping.component_mul(&(target[1] - frame.twist));
        let force = |w: &Vec6| w.fixed_rows::<3>(0).norm();
        self.last = [position.norm(), force(&spring), force(&damper)];
        let wrench = spring + damper + HoldLaw::weight_share(b, &frame.pose);
        let j = &frame.jacobian;
        torques.copy_from(&dynamics::gravity(&b.model, &b.x_wr, q));
        *torques += &sensors.qd * b.joint_friction;
        torques.gemv_tr(1.0, j, &wrench, 1.0);
        // −d₀ N_dynᵀ (q̇ + k₀(q − q₀)), N_dynᵀ = I − Jᵀ Λ J M̂⁻¹ from its own estimate M̂, as the
        // adaptive law's (none where M̂ or Λ is singular).
        let m = dynamics::crba(&b.dynamics_estimate, &b.x_wr, q);
        let posture = (&sensors.q - DVector::from_column_slice(&b.q_initial)) * self.posture_gain;
        let damping = (&sensors.qd + posture) * -self.null_damping;
        if let Some(null) = dynamically_consistent_null_torque(&m, j, &damping) {
            *torques += null;
        }
        message
    }

    fn telemetry(&self) -> Telemetry {
        Telemetry {
            signals: SIGNALS
                .iter()
                .zip(self.last)
                .map(|(name, v)| (name.to_string(), v))
                .collect(),
            ..self.paper.telemetry()
        }
    }
}
