//! The grasp wrench from a fixed impulse joint (docs/architecture.md, "The physics with rapier",
//! measured on rapier 0.36.1).
//!
//! With f1 = rb1.pose · local_frame1 and f2 = rb2.pose · local_frame2 taken *before* the step
//! and h = dt / substeps, the joint applies on body 2 (the object) the force
//! F = −R(f1) · impulses[0..3] / h at f2's origin and the couple C = −A · impulses[3..6] / h,
//! A = `diff_conj1_2_tr(f1.rot, f2.rot)` (≈ ½ R(f1)): the angular rows act along rapier's
//! quaternion-derivative basis. Only the last substep's impulse is stored.

use rapier3d_f64::math::Pose;
use rapier3d_f64::utils::RotationOps;

use crate::math::glam::vec_to_na;
pub use crate::team::JointWrench;

/// Converts stored joint impulses to the wrench on body 2, from the pre-step joint frames.
pub fn wrench_from_impulses(impulses: &[f64; 6], f1: &Pose, f2: &Pose, h_sub: f64) -> JointWrench {
    let lin = f1.rotation * rapier3d_f64::math::Vector::new(impulses[0], impulses[1], impulses[2]);
    let sign = if f1.rotation.dot(f2.rotation) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let a = f1.rotation.diff_conj1_2_tr(&f2.rotation) * sign;
    let ang = a * rapier3d_f64::math::Vector::new(impulses[3], impulses[4], impulses[5]);
    JointWrench {
        force: -vec_to_na(lin) / h_sub,
        couple: -vec_to_na(ang) / h_sub,
        point: vec_to_na(f2.translation),
    }
}

/// Position [m] and angle [rad] between the two frames of a joint.
pub fn separation(f1: &Pose, f2: &Pose) -> (f64, f64) {
    let d = (f1.translation - f2.translation).length();
    let rel = f1.rotation.inverse() * f2.rotation;
    // 2·atan2(|v|, |w|): accurate for small angles (acos of the dot is not).
    let ang = 2.0 * rel.xyz().length().atan2(rel.w.abs());
    (d, ang)
}
