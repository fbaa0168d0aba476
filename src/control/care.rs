//! Continuous algebraic Riccati equation AᵀX + XA − XBR⁻¹BᵀX + Q = 0 (stabilising solution).
//!
//! [`solve_care`]: the matrix sign function of the Hamiltonian with determinant scaling (the
//! family of methods Drake and SLICOT use for dense problems), then Newton–Kleinman refinement
//! with Lyapunov solves, then a check that A − BK is Hurwitz. Hand-written because no
//! maintained Rust crate solves it on nalgebra.

use nalgebra::{DMatrix, DVector};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CareError {
    #[error("dimensions do not agree: {0}")]
    Shape(String),
    #[error("R is not symmetric positive definite")]
    RNotPositiveDefinite,
    #[error(
        "no stabilising solution: the Hamiltonian has eigenvalues on or near the imaginary axis \
         ((A, B) not stabilisable or (A, Q) not detectable)"
    )]
    NoStabilisingSolution,
    #[error("the solution does not stabilise A − BK (max real part of its eigenvalues {0:.3e})")]
    NotStabilising(f64),
}

/// Solution of a CARE.
#[derive(Clone, Debug)]
pub struct CareSolution {
    /// The stabilising X = Xᵀ ≥ 0, n × n.
    pub x: DMatrix<f64>,
    /// The gain K = R⁻¹BᵀX, m × n.
    pub k: DMatrix<f64>,
    /// ‖AᵀX + XA − XBR⁻¹BᵀX + Q‖_F / max(1, ‖Q‖_F, ‖X‖_F).
    pub relative_residual: f64,
}

/// Residual AᵀX + XA − XBR⁻¹BᵀX + Q.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r_inv: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    a.transpose() * x + x * a - x * b * r_inv * b.transpose() * x + q
}

/// Solves AᵀX + XA + Q = 0 (A Hurwitz) through the Kronecker form; fine up to n ≈ 30.
pub fn solve_lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let at = a.transpose();
    let mut big = DMatrix::zeros(n * n, n * n);
    // vec(AᵀX + XA) = (I ⊗ Aᵀ + Aᵀ ⊗ I) vec(X), column-major vec.
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                big[(i * n + j, i * n + k)] += at[(j, k)];
                big[(i * n + j, k * n + j)] += at[(i, k)];
            }
        }
    }
    let rhs = DVector::from_column_slice((-q).as_slice());
    let sol = big.lu().solve(&rhs)?;
    let x = DMatrix::from_column_slice(n, n, sol.as_slice());
    Some((&x + x.transpose()) * 0.5)
}

/// Largest real part of the eigenvalues of a square matrix.
pub fn spectral_abscissa(m: &DMatrix<f64>) -> f64 {
    m.clone()
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The sign iteration's cap and its convergence test (relative change of Z per step; the
/// iteration converges quadratically).
const SIGN_MAX_ITERATIONS: usize = 100;
const SIGN_TOLERANCE: f64 = 1e-13;
/// Relative singular-value cut of the stable-subspace least squares.
const SUBSPACE_RCOND: f64 = 1e-13;
/// Newton–Kleinman refinement: at most this many Lyapunov solves, stopped once the relative
/// residual is below the tolerance (rounding level) or stops decreasing.
const REFINEMENT_STEPS: usize = 6;
const REFINEMENT_TOLERANCE: f64 = 1e-14;

/// The matrix sign function of the Hamiltonian `z` by the scaled Newton iteration
/// Z ← (Z/c + c Z⁻¹)/2 (c = |det Z|^(1/2n) balances the eigenvalue magnitudes).
fn matrix_sign(mut z: DMatrix<f64>, n: usize) -> Result<DMatrix<f64>, CareError> {
    for _ in 0..SIGN_MAX_ITERATIONS {
        let lu = z.clone().lu();
        let det = lu.determinant();
        let Some(z_inv) = lu.try_inverse() else {
            return Err(CareError::NoStabilisingSolution);
        };
        let c = if det.is_finite() && det != 0.0 {
            det.abs().powf(1.0 / (2 * n) as f64)
        } else {
            1.0
        };
        let z_next = (&z / c + &z_inv * c) * 0.5;
        let change = (&z_next - &z).norm() / z_next.norm();
        z = z_next;
        if !z.iter().all(|v| v.is_finite()) {
            return Err(CareError::NoStabilisingSolution);
        }
        if change < SIGN_TOLERANCE {
            return Ok(z);
        }
    }
    Err(CareError::NoStabilisingSolution)
}

/// X from the sign W of the Hamiltonian: (W + I)[I; X] = 0, i.e. [W12; W22 + I] X =
/// −[W11 + I; W21], by least squares; symmetrised.
fn stable_subspace(w: &DMatrix<f64>, n: usize) -> Result<DMatrix<f64>, CareError> {
    let mut lhs = DMatrix::zeros(2 * n, n);
    let mut rhs = DMatrix::zeros(2 * n, n);
    let eye = DMatrix::<f64>::identity(n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &eye));
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let svd = lhs.svd(true, true);
    let x = svd
        .solve(&rhs, SUBSPACE_RCOND)
        .map_err(|_| CareError::NoStabilisingSolution)?;
    Ok((&x + x.transpose()) * 0.5)
}

/// The stabilising solution of the CARE for (A, B, Q, R).
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution, CareError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(CareError::Shape(format!(
            "A {:?}, B {:?}, Q {:?}, R {:?}",
            a.shape(),
            b.shape(),
            q.shape(),
            r.shape()
        )));
    }
    let r_chol = r
        .clone()
        .cholesky()
        .ok_or(CareError::RNotPositiveDefinite)?;
    let r_inv = r_chol.inverse();
    let g = b * &r_inv * b.transpose();
    // Hamiltonian H = [A  −G; −Q  −Aᵀ].
    let mut z = DMatrix::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-&g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = matrix_sign(z, n)?;
    let mut x = stable_subspace(&w, n)?;
    // Newton–Kleinman refinement: each step solves a Lyapunov equation on the closed loop.
    let scale = |x: &DMatrix<f64>| 1f64.max(q.norm()).max(x.norm());
    let mut res = care_residual(a, b, q, &r_inv, &x).norm() / scale(&x);
    for _ in 0..REFINEMENT_STEPS {
        if res < REFINEMENT_TOLERANCE {
            break;
        }
        let k = &r_inv * b.transpose() * &x;
        let acl = a - b * &k;
        let Some(x_new) = solve_lyapunov(&acl, &(q + k.transpose() * r * &k)) else {
            break;
        };
        let res_new = care_residual(a, b, q, &r_inv, &x_new).norm() / scale(&x_new);
        if res_new.is_nan() || res_new >= res {
            break;
        }
        x = x_new;
        res = res_new;
    }
    let k = &r_inv * b.transpose() * &x;
    let abscissa = spectral_abscissa(&(a - b * &k));
    if abscissa.is_nan() || abscissa >= 0.0 {
        return Err(CareError::NotStabilising(abscissa));
    }
    Ok(CareSolution {
        x,
        k,
        relative_residual: res,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_has_the_closed_form_solution() {
        // ẍ = u, Q = diag(q1, q2), R = r: X = [[√(q1(q2 + 2r√(q1/r)... )]] — check against
        // the scalar closed form X12 = √(q1 r), X22 = √(r(q2 + 2 X12)), X11 = X12 X22 / r.
        let (q1, q2, r) = (2500.0, 10.0, 0.1);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![q1, q2]));
        let rm = DMatrix::from_element(1, 1, r);
        let s = solve_care(&a, &b, &q, &rm).unwrap();
        let x12 = (q1 * r).sqrt();
        let x22 = (r * (q2 + 2.0 * x12)).sqrt();
        let x11 = x12 * x22 / r;
        let want = DMatrix::from_row_slice(2, 2, &[x11, x12, x12, x22]);
        let e = (&s.x - &want).norm() / want.norm();
        println!(
            "double integrator: rel error {e:.2e}, residual {:.2e}",
            s.relative_residual
        );
        assert!(e < 1e-12);
    }

    #[test]
    fn unstabilisable_pair_is_refused() {
        // ẋ = x (unstable), no input authority.
        let a = DMatrix::from_element(1, 1, 1.0);
        let b = DMatrix::from_element(1, 1, 0.0);
        let q = DMatrix::from_element(1, 1, 1.0);
        let r = DMatrix::from_element(1, 1, 1.0);
        let e = solve_care(&a, &b, &q, &r).unwrap_err();
        println!("{e}");
        assert!(matches!(
            e,
            CareError::NoStabilisingSolution | CareError::NotStabilising(_)
        ));
    }
}
