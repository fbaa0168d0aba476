//! The leader's estimate of the human arm's impedance, eqs. (3)–(5) and (13)–(17).
//!
//! Model (4)–(5): f_h = Y_h(p_h, ṗ_h) π_h with Y_h = [−diag(ṗ_h)  −diag(p_h)  I₃] and
//! π_h = [d_h; k_h; K_h p_h,d] ∈ R⁹. Recursive least squares with forgetting λ (13)–(15):
//! e_k = f_k − Y_k π̂_{k−1}, L_k = P_{k−1}Y_kᵀ(λI + Y_kP_{k−1}Y_kᵀ)⁻¹, π̂_k = π̂_{k−1} + L_k e_k,
//! P_k = (I − L_kY_k)P_{k−1}/λ.
//!
//! Numerical care: the 3 × 3 innovation matrix is inverted through its Cholesky factor (it is
//! SPD while P is); P is symmetrised after each update; and, because with λ < 1 and no
//! excitation P grows as λ⁻ᵏ in the unexcited directions (covariance wind-up), its eigenvalues
//! are clipped at P₀ whenever a diagonal entry exceeds 2P₀.
//!
//! Excitation test (16): ‖P_{k−1}Y_kᵀ‖_F > α. Confidence index (17), as docs/method.md, "The
//! leader's shared-control layer", reads it: I_c = 1 when ‖e_k‖ < ε̄ and there has been a window of
//! length ≥ Δ in which (16) held at every sample. Read literally, (17) drops back to 0 whenever the
//! a-priori error exceeds ε̄, which any visible change of the human's stiffness causes (the RLS
//! lags it by ≈ 1/(1 − λ) samples); the admittance then brings the object to the human's target,
//! where nothing excites the estimator any more, and I_c stays 0. The paper reports a single t_c
//! and shared control afterwards, so by default the index latches (`gains.confidence_latch =
//! true`); `false` gives the literal reading.

use nalgebra::{Matrix3, SMatrix, SVector};

use crate::math::Vec3;

pub type Pi = SVector<f64, 9>;
type Regressor = SMatrix<f64, 3, 9>;

/// Y_h(p_h, ṗ_h) of eq. (5).
pub fn regressor(p: &Vec3, v: &Vec3) -> Regressor {
    let mut y = Regressor::zeros();
    for k in 0..3 {
        y[(k, k)] = -v[k];
        y[(k, 3 + k)] = -p[k];
        y[(k, 6 + k)] = 1.0;
    }
    y
}

/// Below this stiffness [N/m] an axis has no recoverable p_h,d (K p_h,d / k would only amplify
/// the estimate's noise); `split` reports 0 there.
pub const MIN_STIFFNESS_FOR_TARGET_N_PER_M: f64 = 1e-6;

/// The anti-wind-up clips P's eigenvalues once its largest diagonal entry exceeds this
/// multiple of P₀ (the eigendecomposition then runs once every ~350 unexcited ticks rather
/// than every tick).
pub const COVARIANCE_CLIP_MARGIN: f64 = 2.0;

/// Stiffness k_h, damping d_h and desired position p_h,d of a parameter vector.
pub fn split(pi: &Pi) -> (Vec3, Vec3, Vec3) {
    let d = Vec3::new(pi[0], pi[1], pi[2]);
    let k = Vec3::new(pi[3], pi[4], pi[5]);
    let kp = Vec3::new(pi[6], pi[7], pi[8]);
    // p_h,d = K_h⁻¹ (K_h p_h,d), guarded where the stiffness is (near) zero.
    let pd = Vec3::from_fn(|i, _| {
        if k[i].abs() > MIN_STIFFNESS_FOR_TARGET_N_PER_M {
            kp[i] / k[i]
        } else {
            0.0
        }
    });
    (k, d, pd)
}

#[derive(Clone, Debug)]
pub struct HumanRls {
    pub pi: Pi,
    p: SMatrix<f64, 9, 9>,
    lambda: f64,
    alpha: f64,
    eps_bar: f64,
    /// Samples of the excitation window Δ.
    window_ticks: u64,
    p_max: f64,
    /// Consecutive samples at which (16) held.
    excited_run: u64,
    /// A window ≥ Δ of excitation has occurred.
    pub window_seen: bool,
    /// Last a-priori error ‖e_k‖ [N] and excitation ‖P Yᵀ‖.
    pub last_error: f64,
    pub last_excitation: f64,
    /// I_c after the last update.
    pub confident: bool,
    /// Once 1, I_c stays 1.
    latch: bool,
}

impl HumanRls {
    pub fn new(
        initial: Pi,
        p0: f64,
        lambda: f64,
        alpha: f64,
        eps_bar: f64,
        delta_s: f64,
        dt: f64,
    ) -> Self {
        HumanRls {
            pi: initial,
            p: SMatrix::<f64, 9, 9>::identity() * p0,
            lambda,
            alpha,
            eps_bar,
            window_ticks: (delta_s / dt).round() as u64,
            p_max: p0,
            excited_run: 0,
            window_seen: false,
            last_error: f64::INFINITY,
            last_excitation: 0.0,
            confident: false,
            latch: false,
        }
    }

    /// Keeps I_c at 1 once it has risen (see `gains.confidence_latch`).
    pub fn latched(mut self, latch: bool) -> Self {
        self.latch = latch;
        self
    }

    /// One RLS update with the measured human force `f` [N] at hand position `p`, velocity `v`;
    /// returns I_c.
    pub fn update(&mut self, p: &Vec3, v: &Vec3, f: &Vec3) -> bool {
        let y = regressor(p, v);
        let e = f - y * self.pi;
        let pyt = self.p * y.transpose();
        self.last_excitation = pyt.norm();
        let s: Matrix3<f64> = Matrix3::identity() * self.lambda + y * pyt;
        if let Some(ch) = s.cholesky() {
            let l = pyt * ch.inverse();
            self.pi += l * e;
            let p = (self.p - l * (y * self.p)) / self.lambda;
            self.p = (p + p.transpose()) * 0.5;
            // Anti-wind-up: clip P's eigenvalues at P₀ (only the unexcited directions grow; a
            // uniform rescaling would also freeze the excited ones).
            if self.p.diagonal().max() > COVARIANCE_CLIP_MARGIN * self.p_max {
                let eig = self.p.symmetric_eigen();
                let clipped = eig.eigenvalues.map(|l| l.min(self.p_max));
                self.p = eig.eigenvectors
                    * SMatrix::<f64, 9, 9>::from_diagonal(&clipped)
                    * eig.eigenvectors.transpose();
            }
        }
        if self.last_excitation > self.alpha {
            self.excited_run += 1;
        } else {
            self.excited_run = 0;
        }
        if self.excited_run >= self.window_ticks {
            self.window_seen = true;
        }
        self.last_error = e.norm();
        self.confident =
            (self.latch && self.confident) || (self.window_seen && self.last_error < self.eps_bar);
        self.confident
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regressor_reproduces_the_spring_damper() {
        let (k, d, pd) = (
            Vec3::new(100.0, 50.0, 10.0),
            Vec3::new(20.0, 5.0, 1.0),
            Vec3::new(0.1, -0.2, 0.9),
        );
        let pi = Pi::from_column_slice(&[
            d.x,
            d.y,
            d.z,
            k.x,
            k.y,
            k.z,
            k.x * pd.x,
            k.y * pd.y,
            k.z * pd.z,
        ]);
        let (p, v) = (Vec3::new(0.3, 0.1, 0.94), Vec3::new(-0.2, 0.4, 0.0));
        let f = k.component_mul(&(pd - p)) - d.component_mul(&v);
        assert!((regressor(&p, &v) * pi - f).norm() < 1e-12);
        let (k2, d2, pd2) = split(&pi);
        assert!((k2 - k).norm() + (d2 - d).norm() + (pd2 - pd).norm() < 1e-12);
    }
}
