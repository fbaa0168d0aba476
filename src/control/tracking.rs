//! A joint-space tracking law (the stand-in that preceded the adaptive law (41)–(47), used
//! to drive the comparison with the analytic reference through real motions, and as the
//! "ideal tracker" of x_v): q_d follows the robot's χ_v of Σ_h by differential IK (damped pseudo-inverse, base and arm together,
//! q̇_d = J⁺(ẋ_d + K_ik e)), and τ = M(q)(q̈_d + K_d(q̇_d − q̇) + K_p(q_d − q)) + C q̇ + g + η q̇
//! plus J_hᵀ h_share with h_share = (1/N)·(the object's inertial and gravity wrench at Σ_h
//! for the desired motion).

use nalgebra::{DMatrix, DVector};

use super::agent::{Belief, LocalSensors};
use super::trajectory_observer::{Chi, predict};
use crate::math::{Vec6, stack};
use crate::model::dynamics::{crba, rnea};
use crate::model::ik::pose_error;
use crate::model::kinematics::FrameState;

/// λ of the damped least squares J Jᵀ + λ I in the tracking law's differential IK [m², rad²]:
/// it keeps J Jᵀ invertible at a singular configuration and is negligible elsewhere.
const IK_DAMPING: f64 = 1e-6;

#[derive(Clone, Debug)]
pub struct TrackingLaw {
    q_d: DVector<f64>,
    qd_d: DVector<f64>,
    qdd_d: DVector<f64>,
    /// Joint-space PD natural frequency [rad/s] (critically damped).
    omega: f64,
    /// Differential-IK error gain [1/s].
    k_ik: f64,
}

impl TrackingLaw {
    pub fn new(belief: &Belief) -> Self {
        let n = belief.model.ndof();
        TrackingLaw {
            q_d: DVector::from_column_slice(&belief.q_initial),
            qd_d: DVector::zeros(n),
            qdd_d: DVector::zeros(n),
            omega: 30.0,
            k_ik: 50.0,
        }
    }

    /// Advances q_d by one tick towards `chi_now` (the robot's χ_v, valid now) and returns the
    /// joint torques.
    pub fn torques(
        &mut self,
        belief: &Belief,
        s: &LocalSensors,
        frame: &FrameState,
        chi_now: &Chi,
    ) -> DVector<f64> {
        let dt = belief.dt_s;
        let n = belief.model.ndof();
        let chi = predict(chi_now, dt);
        let target = crate::math::Iso3::from_parts(
            chi[0].fixed_rows::<3>(0).into_owned().into(),
            crate::math::Quat::from_scaled_axis(chi[0].fixed_rows::<3>(3).into_owned()),
        );
        let desired = belief.operational_frame(self.q_d.as_slice(), self.qd_d.as_slice());
        let e = pose_error(&target, &desired.pose);
        let j = &desired.jacobian;
        let jjt = j * j.transpose() + DMatrix::identity(6, 6) * IK_DAMPING;
        let v = DVector::from_column_slice((chi[1] + self.k_ik * e).as_slice());
        // Damped JJᵀ is positive definite for any finite Jacobian; a non-finite one (a state
        // gone wrong) gives non-finite torques, which the run stops on, naming them.
        let qd_new = match jjt.cholesky() {
            Some(c) => j.transpose() * c.solve(&v),
            None => DVector::from_element(j.ncols(), f64::NAN),
        };
        self.qdd_d = (&qd_new - &self.qd_d) / dt;
        self.qd_d = qd_new;
        self.q_d += &self.qd_d * dt;

        let q = s.q.as_slice();
        let m = crba(&belief.model, &belief.x_wr, q);
        let bias = rnea(
            &belief.model,
            &belief.x_wr,
            q,
            s.qd.as_slice(),
            &vec![0.0; n],
        );
        let (kp, kd) = (self.omega * self.omega, 2.0 * self.omega);
        let acc = &self.qdd_d + (&self.qd_d - &s.qd) * kd + (&self.q_d - &s.q) * kp;
        // The object's wrench for the desired motion at Σ_h, shared equally (orientation fixed).
        let o = &belief.object;
        let a_d = chi_now[2].fixed_rows::<3>(0).into_owned();
        let f = o.mass_kg * (a_d - belief.gravity);
        let r_hc = frame.pose.rotation * o.com_in_h;
        let share: Vec6 = stack(&f, &r_hc.cross(&f)) / belief.team_size as f64;
        m * acc + bias + &s.qd * belief.joint_friction + frame.jacobian.transpose() * share
    }
}
