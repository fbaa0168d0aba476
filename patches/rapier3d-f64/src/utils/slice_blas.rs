//! PATCH (comanip, patches/README.md): nalgebra 0.35's `dot` and `axpy` of column vectors on
//! slices, with its arithmetic in its order (the same bits), for the solver's and the
//! multibodies' short vectors, where building nalgebra's views cost more than the products.

use crate::math::Real;

/// nalgebra 0.35's `dot` of two column vectors (`Matrix::dotx`) term for term, so that the
/// result is the same to the bit: eight accumulators over the blocks of eight, folded into the sum as (0 + 4), (1 + 5), (2 + 6),
// (3 + 7), then the remaining terms one by one.
#[inline(always)]
pub fn dot_like_nalgebra(a: &[Real], b: &[Real]) -> Real {
    assert_eq!(a.len(), b.len(), "dot: mismatched lengths");
    let mut acc = [0.0; 8];
    let blocks = a.len() / 8;
    for (x, y) in a[..8 * blocks]
        .chunks_exact(8)
        .zip(b[..8 * blocks].chunks_exact(8))
    {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut res: Real = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in a[8 * blocks..].iter().zip(&b[8 * blocks..]) {
        res += x * y;
    }
    res
}

/// nalgebra's `y.axpy(a, x, 1)` computes `a · x · 1 + 1 · y` per entry (`array_axcpy`); both
/// factors of one are exact, so this is `y + a · x`, to the bit.
#[inline(always)]
pub fn axpy_like_nalgebra(y: &mut [Real], a: Real, x: &[Real]) {
    assert_eq!(y.len(), x.len(), "axpy: mismatched lengths");
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// [`dot_like_nalgebra`] with the length a constant for a rigid body (6) and an 8-DOF
/// multibody, which the compiler unrolls.
#[inline(always)]
pub fn dot_sized(a: &[Real], b: &[Real]) -> Real {
    #[inline(always)]
    fn fixed<const N: usize>(a: &[Real], b: &[Real]) -> Real {
        let (a, b): (&[Real; N], &[Real; N]) = (a.try_into().unwrap(), b.try_into().unwrap());
        dot_like_nalgebra(a, b)
    }
    match a.len() {
        6 => fixed::<6>(a, b),
        8 => fixed::<8>(a, b),
        _ => dot_like_nalgebra(a, b),
    }
}

/// [`axpy_like_nalgebra`] with the length a constant for 6 and 8, as [`dot_sized`].
#[inline(always)]
pub fn axpy_sized(y: &mut [Real], a: Real, x: &[Real]) {
    #[inline(always)]
    fn fixed<const N: usize>(y: &mut [Real], a: Real, x: &[Real]) {
        let (y, x): (&mut [Real; N], &[Real; N]) = (y.try_into().unwrap(), x.try_into().unwrap());
        axpy_like_nalgebra(y, a, x)
    }
    match x.len() {
        6 => fixed::<6>(y, a, x),
        8 => fixed::<8>(y, a, x),
        _ => axpy_like_nalgebra(y, a, x),
    }
}
