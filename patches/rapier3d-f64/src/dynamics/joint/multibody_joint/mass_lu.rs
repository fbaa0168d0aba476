//! PATCH (comanip, the mass matrices' LU in place; patches/README.md): the LU factorisation
//! with partial pivoting of a multibody's (augmented) mass matrix, kept between steps.
//!
//! `nalgebra::LU::new` takes its matrix by value and builds a new permutation sequence, so
//! every step cloned both mass matrices and allocated four times per multibody, and its
//! generic views cost about 3 k instructions per 8 × 8 factorisation. This type refactors in
//! its own storage and performs nalgebra 0.35's arithmetic (`LU::new`, `gauss_step`,
//! `gauss_step_swap`, `LU::solve_mut`) operation for operation, in the same order, so its
//! factors and solutions are the same to the bit (comanip's `tests/model.rs` compares them).

use crate::alloc_prelude::*;
use crate::math::Real;
use na::{DMatrix, Dim, Matrix, StorageMut};

/// `P A = L U` of a square matrix, `L` unit lower triangular: the factors packed in one
/// column-major matrix, `P` as the row swaps applied in order.
#[derive(Clone, Debug)]
pub struct MassLu {
    lu: DMatrix<Real>,
    swaps: Vec<(usize, usize)>,
}

impl Default for MassLu {
    fn default() -> Self {
        MassLu {
            lu: DMatrix::zeros(0, 0),
            swaps: Vec::new(),
        }
    }
}

impl MassLu {
    /// The factors packed as nalgebra's `LU` keeps them: `U` on and above the diagonal, `L`
    /// (without its unit diagonal) below.
    pub fn packed(&self) -> &DMatrix<Real> {
        &self.lu
    }

    /// The row swaps `(i, j)` of `P`, applied in order.
    pub fn swaps(&self) -> &[(usize, usize)] {
        &self.swaps
    }

    /// Factors the leading `dim × dim` block of `m` (reusing this factorisation's storage).
    pub fn factor(&mut self, m: &DMatrix<Real>, dim: usize) {
        assert!(
            dim <= m.nrows() && dim <= m.ncols(),
            "MassLu: block out of range"
        );
        if self.lu.shape() != (dim, dim) {
            self.lu = DMatrix::zeros(dim, dim);
        }
        let rows = m.nrows();
        let src = m.as_slice();
        let a = self.lu.as_mut_slice();
        for c in 0..dim {
            a[c * dim..(c + 1) * dim].copy_from_slice(&src[c * rows..c * rows + dim]);
        }
        self.swaps.clear();
        // The same code with the dimension a constant for the common sizes: the compiler then
        // unrolls the short loops (an 8 × 8 costs a fraction of the generic loops).
        match dim {
            6 => factor_packed(a, 6, &mut self.swaps),
            8 => factor_packed(a, 8, &mut self.swaps),
            n => factor_packed(a, n, &mut self.swaps),
        }
    }

    /// Solves `A x = b` in place, column by column, as `nalgebra::LU::solve_mut` does;
    /// `false` if `U` has a zero on its diagonal (then `b` is partly overwritten, as there).
    pub fn solve_mut<R2: Dim, C2: Dim, S2: StorageMut<Real, R2, C2>>(
        &self,
        b: &mut Matrix<Real, R2, C2, S2>,
    ) -> bool {
        let n = self.lu.nrows();
        assert_eq!(n, b.nrows(), "LU solve matrix dimension mismatch.");
        let a = self.lu.as_slice();
        for &(i1, i2) in &self.swaps {
            b.swap_rows(i1, i2);
        }
        if b.ncols() == 1 && b.strides().0 == 1 {
            // One column whose entries are adjacent (rapier's Jacobian buffer and its
            // generalized forces): solved in place.
            // SAFETY: the column's `n` entries are adjacent (row stride 1) and `b` is
            // borrowed mutably for the slice's lifetime.
            let x = unsafe { core::slice::from_raw_parts_mut(b.as_mut_ptr(), n) };
            return match n {
                6 => solve_packed(a, 6, x, true),
                8 => solve_packed(a, 8, x, true),
                n => solve_packed(a, n, x, true),
            };
        }
        // Each column through a buffer on the stack: a strided view's indexing costs more
        // than the arithmetic. nalgebra solves L for every column, then U column by column
        // until a zero on U's diagonal; after such a failure the later columns get only L here
        // too, so that `b` ends the same.
        const BUF: usize = 16;
        let mut ok = true;
        let mut heap = Vec::new();
        for k in 0..b.ncols() {
            let mut x = b.column_mut(k);
            let mut buf = [0.0; BUF];
            let v: &mut [Real] = if n <= BUF {
                &mut buf[..n]
            } else {
                heap.resize(n, 0.0);
                &mut heap[..]
            };
            for (r, v) in v.iter_mut().enumerate() {
                *v = x[r];
            }
            match n {
                6 => ok &= solve_packed(a, 6, v, ok),
                8 => ok &= solve_packed(a, 8, v, ok),
                n => ok &= solve_packed(a, n, v, ok),
            }
            for (r, v) in v.iter().enumerate() {
                x[r] = *v;
            }
        }
        ok
    }
}

/// `LU::new`'s loop on the packed column-major `n × n` matrix `a`.
#[inline(always)]
fn factor_packed(a: &mut [Real], n: usize, swaps: &mut Vec<(usize, usize)>) {
    let a = &mut a[..n * n];
    for i in 0..n {
        // `icamax` over rows i.. of column i: the first entry of largest magnitude.
        let mut piv = i;
        let mut the_max = a[i * n + i].abs();
        for r in i + 1..n {
            let val = a[i * n + r].abs();
            if val > the_max {
                the_max = val;
                piv = r;
            }
        }
        let diag = a[i * n + piv];
        if diag == 0.0 {
            // No non-zero entries on this column.
            continue;
        }
        if piv != i {
            swaps.push((i, piv));
            for c in 0..i {
                a.swap(c * n + i, c * n + piv);
            }
            a.swap(i * n + i, i * n + piv);
        }
        // The multipliers: nalgebra scales by the reciprocal (`coeffs *= 1 / diag`).
        let inv_diag = 1.0 / diag;
        for r in i + 1..n {
            a[i * n + r] *= inv_diag;
        }
        let (left, right) = a.split_at_mut((i + 1) * n);
        let coeffs = &left[i * n + i + 1..i * n + n];
        for col in right.chunks_exact_mut(n) {
            if piv != i {
                col.swap(i, piv);
            }
            // `axpy(-pivot_row[k], coeffs, 1)`: y = (−p·x)·1 + 1·y, that is y + (−p)·x.
            let p = -col[i];
            for (y, x) in col[i + 1..].iter_mut().zip(coeffs) {
                *y += p * x;
            }
        }
    }
}

/// `LU::solve_mut`'s two triangular solves (after the row swaps) for one column `x`; `U`'s
/// only if `upper`. `false` if `U` has a zero on its diagonal.
#[inline(always)]
fn solve_packed(a: &[Real], n: usize, x: &mut [Real], upper: bool) -> bool {
    let a = &a[..n * n];
    let x = &mut x[..n];
    // L (unit diagonal): `coeff = b[i] / 1` is b[i] exactly.
    for i in 0..n.saturating_sub(1) {
        let coeff = x[i];
        for r in i + 1..n {
            x[r] += -coeff * a[i * n + r];
        }
    }
    if !upper {
        return false;
    }
    for i in (0..n).rev() {
        let diag = a[i * n + i];
        if diag == 0.0 {
            return false;
        }
        let coeff = x[i] / diag;
        x[i] = coeff;
        for r in 0..i {
            x[r] += -coeff * a[i * n + r];
        }
    }
    true
}
