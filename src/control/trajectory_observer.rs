//! The followers' distributed observer of χ_v = [x_v; ẋ_v; ẍ_v], eq. (39), made dimensionally
//! consistent (docs/method.md, "The distributed estimation (eqs. 26–40), as built"):
//!
//! ^iχ̂̇ = A_χ ^iχ̂ − μ₁ B_χ B_χᵀ P_χ⁻¹ ν̂_i − μ₂ B_χ sign(B_χᵀ P_χ⁻¹ ν̂_i),
//! ν̂_i = Σ_{j∈N_i, j≠l} (^iχ̂ − ^jχ̂) + b_i (^iχ̂ − χ_v),
//!
//! so both corrections act on the jerk, like the leader's own unknown input. The structure is
//! per coordinate: A_χ = A₃ ⊗ I₆ (a triple integrator), B_χ = B₃ ⊗ I₆, P_χ = P₃ ⊗ I₆.
//!
//! Choice of P_χ: P₃⁻¹ = X, the stabilising solution of A₃ᵀX + XA₃ − XB₃B₃ᵀX + I = 0. The
//! tracking error δ of all followers obeys δ̇ = (I ⊗ A − μ₁ H ⊗ BBᵀX)δ + (sign and leader
//! jerk terms), H = L_followers + diag(b) symmetric positive definite for a connected graph.
//! Each mode is A − (μ₁λ_k) B K with K = BᵀX the LQR gain, which stays Hurwitz for any scaling
//! ≥ ½ (the LQR gain margin): the linear part is Hurwitz when μ₁ λ_min(H) ≥ ½. The sign term
//! with μ₂ above the leader's jerk bound makes the tracking finite-time (the paper's [33]).
//! Orientation coordinates are rotation vectors, treated linearly (valid away from ±π, as for
//! the paper's constant orientation). The observer integrates [`SUBSTEPS`] substeps per tick.
//!
//! Beside it, not the paper's: the synchronised relay [`LeaderLog`]
//! (`gains.follower_observer = "relay"`), what the paper's study runs.

use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::control::care::solve_care;

crate::choice! {
    /// How the followers estimate χ_v (`gains.follower_observer`): the paper's finite-time
    /// observer (39), or the synchronised relay ([`LeaderLog`]).
    pub enum FollowerObserver {
        FiniteTime = "finite_time",
        Relay = "relay",
    }
}
use crate::math::Vec6;

/// Explicit-Euler substeps of the observer per tick.
pub const SUBSTEPS: usize = 10;

pub use crate::team::Chi;

/// The followers' estimate of χ_v (keys of `[gains]`; defaults: Table 2): the finite-time
/// observer (39) or the relay.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FollowerObserverGains {
    /// Follower observer gains μ₁, μ₂ (eq. 39).
    pub mu1: f64,
    pub mu2: f64,
    /// Bandwidth ω of the weights that choose P_χ of (39) [rad/s] (default 5): P₃⁻¹ solves the triple
    /// integrator's Riccati equation with Q = diag(ω⁶, ω⁴, ω²) (not in the paper, which only
    /// asks P_χ > 0).
    pub observer_bandwidth: f64,
    /// The followers' estimate of χ_v: `finite_time` (the paper's observer (39)) or `relay`
    /// (the freshest neighbour estimate carried forward by its age; not the paper's, see
    /// `control::trajectory_observer::relay`).
    pub follower_observer: FollowerObserver,
    /// How the relay carries χ_v of leader tick k − H forward to k: `acceleration` (constant
    /// ẍ, [`predict`]), `jerk` (with the log's jerk over the last H ticks,
    /// [`predict_with_jerk`]) or `auto`: the jerk when H is longer than the paper's line of 3
    /// gives ([`RelayCarry::PAPER_HORIZON_TICKS`]), where constant ẍ is what its study's
    /// figures are measured with (docs/method.md measures both).
    pub relay_carry: RelayCarry,
}

crate::choice! {
    /// How the relay carries the leader's χ_v forward over its horizon (`gains.relay_carry`).
    pub enum RelayCarry {
        Auto = "auto",
        Acceleration = "acceleration",
        Jerk = "jerk",
    }
}

impl RelayCarry {
    /// The relay's horizon on the paper's line of 3 with fresh messages [ticks].
    pub const PAPER_HORIZON_TICKS: u64 = 2;

    /// What `auto` means for a horizon of `h` ticks.
    pub fn for_horizon(self, h: u64) -> RelayCarry {
        match self {
            RelayCarry::Auto if h > Self::PAPER_HORIZON_TICKS => RelayCarry::Jerk,
            RelayCarry::Auto => RelayCarry::Acceleration,
            other => other,
        }
    }
}

impl Default for FollowerObserverGains {
    fn default() -> Self {
        FollowerObserverGains {
            mu1: 30.0,
            mu2: 25.0,
            observer_bandwidth: 5.0,
            follower_observer: FollowerObserver::FiniteTime,
            relay_carry: RelayCarry::Auto,
        }
    }
}

/// Upper bound on `gains.observer_bandwidth` [rad/s] (its Riccati weights grow as ω⁶).
pub const MAX_OBSERVER_BANDWIDTH: f64 = 1e3;

impl FollowerObserverGains {
    /// Its keys' ranges (`scene::validate` names a refusal `gains.<field>`).
    pub fn check(&self) -> crate::checks::Checked {
        crate::check_fields!(self; positive: [mu1, mu2, observer_bandwidth])?;
        if self.observer_bandwidth > MAX_OBSERVER_BANDWIDTH {
            return Err(crate::checks::Refusal::new(
                "observer_bandwidth",
                format!(
                    "expected at most {MAX_OBSERVER_BANDWIDTH} rad/s, found {}",
                    self.observer_bandwidth
                ),
            ));
        }
        Ok(())
    }
}

/// X of the triple integrator's CARE with Q = diag(ω⁶, ω⁴, ω²), R = 1 (P₃⁻¹ of the module
/// doc): the weights of a loop of bandwidth about ω [rad/s].
pub fn triple_integrator_p_inv(omega: f64) -> Matrix3<f64> {
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
        omega.powi(6),
        omega.powi(4),
        omega.powi(2),
    ]));
    let r = DMatrix::identity(1, 1);
    let x = solve_care(&a, &b, &q, &r)
        .expect("the triple integrator is controllable and observable")
        .x;
    Matrix3::from_fn(|i, j| x[(i, j)])
}

#[derive(Clone, Debug)]
pub struct TrajectoryObserver {
    pub mu1: f64,
    pub mu2: f64,
    /// B₃ᵀP₃⁻¹: the last row of X.
    k: Vector3<f64>,
    /// ^iχ̂.
    pub chi: Chi,
}

impl TrajectoryObserver {
    pub fn new(mu1: f64, mu2: f64, omega: f64, initial: Chi) -> Self {
        let x = triple_integrator_p_inv(omega);
        TrajectoryObserver {
            mu1,
            mu2,
            k: x.row(2).transpose(),
            chi: initial,
        }
    }

    /// Advances ^iχ̂ by one tick of `dt` in [`SUBSTEPS`] substeps, with the neighbours'
    /// estimates valid at the start of the tick (followers) and, when the leader is a
    /// neighbour, its χ_v; within the tick they are carried forward with [`predict`].
    pub fn step(&mut self, dt: f64, followers: &[Chi], leader: Option<&Chi>) {
        let h = dt / SUBSTEPS as f64;
        for q in 0..SUBSTEPS {
            let tau = q as f64 * h;
            let mut nu: Chi = [Vec6::zeros(); 3];
            for other in followers.iter().chain(leader) {
                let o = predict(other, tau);
                for d in 0..3 {
                    nu[d] += self.chi[d] - o[d];
                }
            }
            // s = B₃ᵀ P₃⁻¹ ν per coordinate.
            let s: Vec6 = nu[0] * self.k[0] + nu[1] * self.k[1] + nu[2] * self.k[2];
            let jerk = -self.mu1 * s - self.mu2 * crate::control::wrench_observer::sign(&s);
            let [x, v, a] = self.chi;
            self.chi = [x + h * v + (0.5 * h * h) * a, v + h * a, a + h * jerk];
        }
    }
}

/// The synchronised relay (`gains.follower_observer = "relay"`, not the paper's (39)): every
/// robot keeps the leader's χ_v by the leader tick it belongs to — the leader its own, each
/// follower the freshest one any neighbour has passed on — and every robot, the leader
/// included, tracks χ_v of the same leader tick k − H carried forward by H ticks with
/// [`predict`], H the age of the leader's information at the robot farthest from it. All
/// robots then track one and the same reference at every tick: a step of the leader's u_v
/// reaches every low-level law at the same tick instead of hop by hop.
///
/// Why not (39): on the sampled network every message is at least a tick old, and there
/// (39)'s sign term cannot slide (its chattering band is set by that delay, whatever the
/// substeps); it leaves millimetres and centimetres per second of disagreement with the leader,
/// which the low-level gains turn into internal wrench (docs/method.md, the followers' estimate).
#[derive(Clone, Debug)]
pub struct LeaderLog {
    /// The leader's χ_v by its tick, oldest first (bounded to `H + KEEP` entries).
    entries: std::collections::VecDeque<(u64, Chi)>,
    /// H [ticks].
    pub horizon: u64,
    /// Constant ẍ or the log's jerk over H.
    pub carry: RelayCarry,
}

impl LeaderLog {
    /// Entries kept beyond the horizon (for lost messages).
    const KEEP: usize = 256;

    /// With χ_v(0) = `start`, which every robot knows (the virtual object at rest where the
    /// object starts, or x_r,d(0)).
    pub fn new(start: Chi, horizon: u64) -> Self {
        LeaderLog {
            entries: std::collections::VecDeque::from([(0, start)]),
            horizon,
            carry: RelayCarry::Acceleration,
        }
    }

    /// Carrying χ_v forward as `carry` says (`auto` resolved for this log's horizon).
    pub fn with_carry(mut self, carry: RelayCarry) -> Self {
        self.carry = carry.for_horizon(self.horizon);
        self
    }

    /// Records χ_v of leader tick `tick` (ignored if not newer than the newest entry).
    pub fn record(&mut self, tick: u64, chi: Chi) {
        if self.entries.back().is_some_and(|(t, _)| *t >= tick) {
            return;
        }
        self.entries.push_back((tick, chi));
        while self.entries.len() > self.horizon as usize + Self::KEEP {
            self.entries.pop_front();
        }
    }

    /// The newest entry (what this robot passes on).
    pub fn newest(&self) -> (u64, Chi) {
        *self.entries.back().expect("the log starts with χ_v(0)")
    }

    /// The common reference at tick `now`: χ_v of leader tick now − H (or the newest older one
    /// if that message was lost) carried forward to `now`, with constant ẍ or with the jerk of
    /// the log over the last H ticks ([`predict_with_jerk`]).
    ///
    /// NOTE: carried forward with constant ẍ ([`predict`]) the reference's velocity is current but
    /// its acceleration H ticks old, and every robot's feedforward misses its own and the object's
    /// acceleration change over H ticks, and the internal wrench grows with H (measured in
    /// docs/method.md, "The network matrix").
    pub fn reference(&self, now: u64, dt: f64) -> Chi {
        let at = now.saturating_sub(self.horizon);
        let newest_at = |limit: u64| {
            self.entries
                .iter()
                .rev()
                .find(|(t, _)| *t <= limit)
                .copied()
        };
        let (tick, chi) = newest_at(at).unwrap_or_else(|| self.entries[0]);
        let age = now.saturating_sub(tick) as f64 * dt;
        if self.carry == RelayCarry::Acceleration {
            return predict(&chi, age);
        }
        let jerk = match newest_at(tick.saturating_sub(self.horizon.max(1))) {
            Some((t0, c0)) if t0 < tick => (chi[2] - c0[2]) / ((tick - t0) as f64 * dt),
            _ => Vec6::zeros(),
        };
        predict_with_jerk(&chi, &jerk, age)
    }
}

/// χ carried forward by `age` seconds with the observer's own model (constant ẍ): a message
/// says when it was valid, so a receiver can compensate its delay.
pub fn predict(chi: &Chi, age: f64) -> Chi {
    let [x, v, a] = *chi;
    [x + v * age + a * (0.5 * age * age), v + a * age, a]
}

/// χ carried forward by `age` seconds with a constant jerk: exact for a cubic.
pub fn predict_with_jerk(chi: &Chi, jerk: &Vec6, age: f64) -> Chi {
    let [x, v, a] = *chi;
    let (h2, h3) = (age * age, age * age * age);
    [
        x + v * age + a * (0.5 * h2) + jerk * (h3 / 6.0),
        v + a * age + jerk * (0.5 * h2),
        a + jerk * age,
    ]
}

/// ‖χ̂ − χ‖ over all 18 entries.
pub fn chi_error(a: &Chi, b: &Chi) -> f64 {
    ((a[0] - b[0]).norm_squared() + (a[1] - b[1]).norm_squared() + (a[2] - b[2]).norm_squared())
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The relay's reference of a cubic trajectory logged every tick is the trajectory
    /// itself, to rounding, however long the horizon; with constant ẍ it is off by the jerk
    /// terms (j h²/2 in velocity, j h in acceleration).
    #[test]
    fn the_relay_carries_a_cubic_forward_exactly() {
        let dt = 1e-3;
        let (c0, c1, c2, c3) = (0.3, -1.2, 2.5, 7.0); // x = c0 + c1 t + c2 t² + c3 t³
        let at = |t: f64| -> Chi {
            let x = c0 + c1 * t + c2 * t * t + c3 * t * t * t;
            let v = c1 + 2.0 * c2 * t + 3.0 * c3 * t * t;
            let a = 2.0 * c2 + 6.0 * c3 * t;
            [
                Vec6::from_element(x),
                Vec6::from_element(v),
                Vec6::from_element(a),
            ]
        };
        for horizon in [1u64, 7, 24] {
            let mut log = LeaderLog::new(at(0.0), horizon).with_carry(RelayCarry::Jerk);
            let now = 500u64;
            for k in 1..=now - horizon {
                log.record(k, at(k as f64 * dt));
            }
            let got = log.reference(now, dt);
            let want = at(now as f64 * dt);
            let err = chi_error(&got, &want);
            let h = horizon as f64 * dt;
            let constant_a = chi_error(&predict(&at((now - horizon) as f64 * dt), h), &want);
            println!("H = {horizon}: error {err:.2e} (constant ẍ: {constant_a:.2e})");
            assert!(err < 1e-9 && constant_a > 1e3 * err.max(1e-12));
        }
    }

    #[test]
    fn p_inv_gives_a_hurwitz_loop_at_half_gain() {
        let x = triple_integrator_p_inv(3.0);
        let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        let b = Vector3::new(0.0, 0.0, 1.0);
        for c in [0.5, 1.0, 10.0, 100.0] {
            let acl = a - c * b * (b.transpose() * x);
            let re = acl
                .complex_eigenvalues()
                .iter()
                .map(|z| z.re)
                .fold(f64::MIN, f64::max);
            println!("scaling {c}: max Re λ = {re:.3}");
            assert!(re < 0.0);
        }
    }
}
