//! Small spatial-algebra helpers shared by the model, the world and the controllers.
//!
//! Conventions (docs/architecture.md, "Frames and conventions"): world frame, z up, SI units.
//! Public twists are `[linear velocity of a point; angular velocity]` and wrenches `[force; moment
//! about that point]`. Internally the dynamics algorithms use Plücker coordinates about the world
//! origin in the order `[angular; linear]` (Featherstone), named `*_plucker`.

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

pub type Vec3 = Vector3<f64>;
pub type Vec6 = Vector6<f64>;
pub type Mat3 = Matrix3<f64>;
pub type Mat6 = Matrix6<f64>;
pub type Iso3 = Isometry3<f64>;
pub type Quat = UnitQuaternion<f64>;

/// Skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation log map: the rotation vector (axis · angle, rad, angle in [0, π]) of `r`,
/// nalgebra's `scaled_axis` in one pass. With q = [w; v] taken with w ≥ 0 (q and −q are the
/// same rotation), s = |v|: θ = 2 atan2(s, w) and the vector is v θ/s. Near the identity, where
/// the controllers call it most (relative rotations of a tick or between robots seeing the same
/// frame), θ/s = (2/w)·atan(x)/x with x = s/w comes from atan's series: for x² < 10⁻⁴ the
/// first omitted term, x¹⁰/11, is below 10⁻²¹ of the result, and no square root or atan2 is
/// needed.
pub fn rotation_log(r: &Quat) -> Vec3 {
    let q = r.quaternion();
    let (w, v) = if q.w >= 0.0 {
        (q.w, q.imag())
    } else {
        (-q.w, -q.imag())
    };
    let s2 = v.norm_squared();
    let x2 = s2 / (w * w);
    let theta_over_s = if x2 < 1e-4 {
        (2.0 / w) * (1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0 - x2 * (1.0 / 7.0 - x2 / 9.0))))
    } else {
        let s = s2.sqrt();
        2.0 * s.atan2(w) / s
    };
    v * theta_over_s
}

/// Orientation error `log(R_b R_aᵀ)` (world frame, rad): the rotation vector taking `a` to `b`.
pub fn orientation_error(b: &Quat, a: &Quat) -> Vec3 {
    rotation_log(&(b * a.inverse()))
}

/// Plücker motion cross product matrix `V×` for `V = [ω; v]`.
pub fn motion_cross(v: &Vec6) -> Mat6 {
    let w = skew(&v.fixed_rows::<3>(0).into_owned());
    let l = skew(&v.fixed_rows::<3>(3).into_owned());
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&l);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
    m
}

/// Plücker force cross product matrix `V×* = −(V×)ᵀ`.
pub fn force_cross(v: &Vec6) -> Mat6 {
    -motion_cross(v).transpose()
}

/// Spatial inertia about the world origin (Plücker `[ω; v]` → `[n_O; p]`) of a body with
/// mass `m`, centre of mass `c` (world) and inertia `i_c` about the COM (world axes).
pub fn spatial_inertia(m: f64, c: &Vec3, i_c: &Mat3) -> Mat6 {
    let cx = skew(c);
    let mut s = Mat6::zeros();
    s.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(i_c + m * cx * cx.transpose()));
    s.fixed_view_mut::<3, 3>(0, 3).copy_from(&(m * cx));
    s.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(m * cx.transpose()));
    s.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(m * Mat3::identity()));
    s
}

/// Moves a wrench `[f; n_a]` (moment about point `a`) to point `b`: `n_b = n_a + (a − b) × f`.
pub fn transport_wrench(w: &Vec6, a: &Vec3, b: &Vec3) -> Vec6 {
    let f = w.fixed_rows::<3>(0).into_owned();
    let n = w.fixed_rows::<3>(3).into_owned() + (a - b).cross(&f);
    stack(&f, &n)
}

/// `[a; b]`.
pub fn stack(a: &Vec3, b: &Vec3) -> Vec6 {
    Vec6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// Top three entries.
pub fn top(v: &Vec6) -> Vec3 {
    v.fixed_rows::<3>(0).into_owned()
}

/// Bottom three entries.
pub fn bottom(v: &Vec6) -> Vec3 {
    v.fixed_rows::<3>(3).into_owned()
}

/// A pose as the 6-vector `[p; rotation vector]` (the paper's x = [p; φ] with φ the log map).
pub fn pose_vector(x: &Iso3) -> Vec6 {
    stack(&x.translation.vector, &rotation_log(&x.rotation))
}

/// Pose from a URDF-style `xyz` and roll-pitch-yaw (fixed axes X, then Y, then Z).
pub fn pose_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Iso3 {
    Iso3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Quat::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// serde of a `DVector<f64>` as a plain sequence `[x1, …, xn]` (nalgebra's own form is
/// `[[x1, …, xn], n, 1]`): what the wire's JSON shows an agent in another language.
pub mod plain_sequence {
    use nalgebra::DVector;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &DVector<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DVector<f64>, D::Error> {
        Vec::<f64>::deserialize(d).map(DVector::from_vec)
    }
}

/// Conversions between nalgebra (the model, the controllers) and rapier's glam types.
pub mod glam {
    use super::*;
    use rapier3d_f64::math::{Pose, Rotation, Vector};

    pub fn vec_to_na(v: Vector) -> Vec3 {
        Vec3::new(v.x, v.y, v.z)
    }
    pub fn vec_from_na(v: &Vec3) -> Vector {
        Vector::new(v.x, v.y, v.z)
    }
    pub fn rot_to_na(r: Rotation) -> Quat {
        Quat::new_normalize(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z))
    }
    pub fn rot_from_na(q: &Quat) -> Rotation {
        Rotation::from_xyzw(q.i, q.j, q.k, q.w)
    }
    pub fn pose_to_na(p: &Pose) -> Iso3 {
        Iso3::from_parts(
            Translation3::from(vec_to_na(p.translation)),
            rot_to_na(p.rotation),
        )
    }
    pub fn pose_from_na(p: &Iso3) -> Pose {
        Pose::from_parts(vec_from_na(&p.translation.vector), rot_from_na(&p.rotation))
    }
}

/// The `q`-quantile of `sorted` (ascending) by nearest rank, `None` when it is empty.
pub fn nearest_rank(sorted: &[f64], q: f64) -> Option<f64> {
    sorted
        .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
        .copied()
}

/// J Jᵀ (6 × 6) of a 6-row matrix J (a task Jacobian, 6 × n) by plain loops over its
/// column-major storage `j` (6 n entries): the lower triangle summed column by column of J, in index order as
/// the textbook product, then mirrored (the product is symmetric: 21 entries, not 36).
/// nalgebra's product of dynamic matrices above 5 × 5 goes to matrixmultiply, which allocates
/// a packing buffer on every call.
pub fn gram_6(j: &[f64]) -> Mat6 {
    assert_eq!(
        j.len() % 6,
        0,
        "gram_6: {} entries are not columns of 6",
        j.len()
    );
    let mut g = Mat6::zeros();
    for col in j.chunks_exact(6) {
        for c in 0..6 {
            for r in c..6 {
                g[(r, c)] += col[r] * col[c];
            }
        }
    }
    for c in 0..6 {
        for r in c + 1..6 {
            g[(c, r)] = g[(r, c)];
        }
    }
    g
}

/// A rigid body's spatial inertia about a point O as (m, h = m c, I_O) — ten numbers instead
/// of [`spatial_inertia`]'s 6 × 6 — applied to Plücker motions `[ω; v_O]` → `[n_O; f]`, and
/// added over bodies (composite inertias) in the same frame.
#[derive(Clone, Copy, Debug)]
pub struct RigidInertia {
    /// Mass [kg], first moment m c [kg·m], inertia about O [kg·m²].
    pub m: f64,
    pub h: Vec3,
    pub i_o: Mat3,
}

impl RigidInertia {
    /// Of a body with mass `m`, centre of mass `c` and inertia `i_c` about it, about the
    /// origin of `c`'s frame: I_O = I_c + m(|c|² I − c cᵀ).
    pub fn from_com(m: f64, c: &Vec3, i_c: &Mat3) -> Self {
        RigidInertia {
            m,
            h: m * c,
            i_o: i_c + m * (c.norm_squared() * Mat3::identity() - c * c.transpose()),
        }
    }

    /// I V = `[I_O ω + h × v; m v − h × ω]`.
    pub fn times(&self, v: &Vec6) -> Vec6 {
        let (w, l) = (top(v), bottom(v));
        stack(
            &(self.i_o * w + self.h.cross(&l)),
            &(self.m * l - self.h.cross(&w)),
        )
    }
}

impl std::ops::AddAssign for RigidInertia {
    fn add_assign(&mut self, o: RigidInertia) {
        self.m += o.m;
        self.h += o.h;
        self.i_o += o.i_o;
    }
}

/// `V × U` for motions `V = [ω; v]`, `U = [ω_u; v_u]`: `[ω × ω_u; ω × v_u + v × ω_u]`
/// ([`motion_cross`] applied, without building the 6 × 6 matrix).
pub fn motion_cross_times(v: &Vec6, u: &Vec6) -> Vec6 {
    let (w, l) = (top(v), bottom(v));
    let (wu, lu) = (top(u), bottom(u));
    stack(&w.cross(&wu), &(w.cross(&lu) + l.cross(&wu)))
}

/// `V ×* F` for a motion `V = [ω; v]` and a force `F = [n; f]`: `[ω × n + v × f; ω × f]`
/// ([`force_cross`] applied).
pub fn force_cross_times(v: &Vec6, f: &Vec6) -> Vec6 {
    let (w, l) = (top(v), bottom(v));
    let (n, ff) = (top(f), bottom(f));
    stack(&(w.cross(&n) + l.cross(&ff)), &w.cross(&ff))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-pass log map is nalgebra's `scaled_axis`, for angles from 10⁻¹² rad to π,
    /// both signs of w, on both sides of the series' threshold, and inverts `from_scaled_axis`.
    #[test]
    fn the_rotation_log_is_nalgebras_scaled_axis() {
        let axes = [
            Vec3::new(0.3, -1.2, 0.7),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(-0.2, 0.1, -2.0),
        ];
        let mut worst: f64 = 0.0;
        for axis in axes {
            let axis = axis.normalize();
            for e in 0..=120 {
                // 10⁻¹² … 1 rad, then up to π.
                let angle = if e <= 100 {
                    10f64.powf(-12.0 + 0.12 * e as f64)
                } else {
                    1.0 + (std::f64::consts::PI - 1.0) * (e - 100) as f64 / 20.0
                };
                let r = Quat::from_scaled_axis(axis * angle);
                for q in [r, Quat::new_unchecked(-r.into_inner())] {
                    let (ours, theirs) = (rotation_log(&q), q.scaled_axis());
                    let e = (ours - theirs).norm() / angle;
                    // At π the axis sign is a choice: the two agree up to it.
                    let e = if angle > std::f64::consts::PI - 1e-9 {
                        e.min((ours + theirs).norm() / angle)
                    } else {
                        e
                    };
                    worst = worst.max(e);
                    let back = (Quat::from_scaled_axis(ours).rotation_to(&q)).angle();
                    assert!(
                        back < 1e-14,
                        "exp(log q) ≠ q by {back:.1e} at {angle:.3e} rad"
                    );
                }
            }
        }
        println!("log map against nalgebra's: worst relative difference {worst:.1e} (limit 1e-14)");
        assert!(worst < 1e-14);
    }

    #[test]
    fn force_cross_is_dual_of_motion_cross() {
        // (a × m) · f = −m · (a ×* f) for any motion a, m and force f.
        let a = Vec6::new(0.3, -1.2, 0.7, 2.0, 0.1, -0.4);
        let m = Vec6::new(-0.5, 0.9, 1.1, 0.3, -2.2, 0.8);
        let f = Vec6::new(1.5, 0.2, -0.3, -0.9, 0.4, 1.7);
        let lhs = (motion_cross(&a) * m).dot(&f);
        let rhs = -m.dot(&(force_cross(&a) * f));
        println!("duality: {lhs:.3e} vs {rhs:.3e}");
        assert!((lhs - rhs).abs() < 1e-12);
    }

    #[test]
    fn the_cross_products_without_matrices_are_the_matrices_applied() {
        let v = Vec6::new(0.3, -1.2, 0.7, 2.0, 0.1, -0.4);
        let u = Vec6::new(-0.5, 0.9, 1.1, 0.3, -2.2, 0.8);
        let (m, f) = (motion_cross_times(&v, &u), force_cross_times(&v, &u));
        let (dm, df) = (
            (m - motion_cross(&v) * u).norm(),
            (f - force_cross(&v) * u).norm(),
        );
        println!("motion ×: {dm:.1e}, force ×*: {df:.1e} (limit 1e-14)");
        assert!(dm < 1e-14 && df < 1e-14);
    }

    #[test]
    fn the_gram_loops_are_nalgebras_product() {
        let j = nalgebra::DMatrix::from_fn(6, 8, |i, k| (i as f64 + 1.0) * 0.3 - k as f64 * 0.7);
        let e = (gram_6(j.as_slice()) - &j * j.transpose()).amax();
        println!("J Jᵀ: {e:.1e} (limit 1e-12)");
        assert!(e < 1e-12);
    }

    #[test]
    fn the_ten_number_inertia_is_the_6x6_one() {
        let (m, c) = (3.0, Vec3::new(0.4, -0.2, 1.1));
        let i_c = Mat3::new(0.5, 0.01, 0.02, 0.01, 0.4, -0.03, 0.02, -0.03, 0.3);
        let v = Vec6::new(0.2, -0.7, 1.3, 1.0, 0.5, -0.3);
        let e = (RigidInertia::from_com(m, &c, &i_c).times(&v) - spatial_inertia(m, &c, &i_c) * v)
            .norm();
        println!("(m, h, I_O) V against the 6 × 6 one: {e:.1e} (limit 1e-13)");
        assert!(e < 1e-13);
    }

    #[test]
    fn spatial_inertia_gives_kinetic_energy() {
        // ½ Vᵀ I V must equal ½ m |v_c|² + ½ ωᵀ I_c ω computed at the COM.
        let (m, c) = (3.0, Vec3::new(0.4, -0.2, 1.1));
        let i_c = Mat3::new(0.5, 0.01, 0.02, 0.01, 0.4, -0.03, 0.02, -0.03, 0.3);
        let w = Vec3::new(0.2, -0.7, 1.3);
        let v_o = Vec3::new(1.0, 0.5, -0.3);
        let v_c = v_o + w.cross(&c);
        let e_com = 0.5 * m * v_c.norm_squared() + 0.5 * w.dot(&(i_c * w));
        let vp = stack(&w, &v_o);
        let e_pl = 0.5 * vp.dot(&(spatial_inertia(m, &c, &i_c) * vp));
        println!("kinetic energy: plucker {e_pl:.12} vs com {e_com:.12}");
        assert!((e_pl - e_com).abs() < 1e-12);
    }
}
