//! Whether a run went numerically wrong: a diverged state or a non-finite controller output.
//! Each check names the tick, the robot and the quantity.

use crate::world::{Truth, World};

/// A grasp that opens wider than this [m] means the simulation diverged: the fixed joints of a
/// healthy run hold orders of magnitude tighter (docs/teams.md lists each run's largest
/// separation, and `tests/run.rs` bounds the hold scene's).
pub const DIVERGED_SEPARATION_M: f64 = 0.01;

/// A joint faster than this many times its URDF speed limit means the simulation diverged
/// (the adaptive law keeps its references within the limits).
pub const DIVERGED_SPEED_FACTOR: f64 = 10.0;

/// An object faster than this [m/s, and rad/s] means the simulation diverged (the paper's
/// circle moves it at r·2π/T = 2.5 m/s).
pub const DIVERGED_OBJECT_SPEED_MPS: f64 = 50.0;

/// Whether the state after a step shows a diverged simulation: a grasp opened past
/// [`DIVERGED_SEPARATION_M`], the object faster than [`DIVERGED_OBJECT_SPEED_MPS`], or a joint
/// faster than [`DIVERGED_SPEED_FACTOR`] times its limit
/// (a team that flies off together keeps its grasps closed). The message names the tick, the
/// robot and the quantity. `truth` is the world's of its last step.
pub fn diverged(world: &World, truth: &Truth) -> Option<String> {
    // Checked every tick: the message is formatted only when something diverged.
    let at = || {
        format!(
            "diverged at tick {} (t = {:.3} s)",
            world.tick(),
            world.time_s()
        )
    };
    for (i, (d, _)) in truth.separations.iter().enumerate() {
        if *d > DIVERGED_SEPARATION_M {
            return Some(format!(
                "{}: the grasp of robot {} separated by {d:.3e} m (a rigid grasp holds to \
                 ~1e-6 m; the limit is {DIVERGED_SEPARATION_M} m)",
                at(),
                i + 1
            ));
        }
    }
    let (v, w) = world.object_velocity();
    if v.norm() > DIVERGED_OBJECT_SPEED_MPS || w.norm() > DIVERGED_OBJECT_SPEED_MPS {
        return Some(format!(
            "{}: the object moves at {:.3e} m/s and {:.3e} rad/s (the limit is \
             {DIVERGED_OBJECT_SPEED_MPS})",
            at(),
            v.norm(),
            w.norm()
        ));
    }
    for (i, speeds) in world.state().chain.qd.iter().enumerate() {
        for (&v, j) in speeds.iter().zip(&world.model().team.model(i).joints) {
            if v.abs() > DIVERGED_SPEED_FACTOR * j.velocity {
                return Some(format!(
                    "{}: joint {} of robot {} moves at {v:.3e} (its URDF limit is {}, the \
                     limit here {DIVERGED_SPEED_FACTOR}× that)",
                    at(),
                    j.name,
                    i + 1,
                    j.velocity
                ));
            }
        }
    }
    None
}

/// The first non-finite joint torque of this tick's controller outputs, as a failure message.
pub fn non_finite_torque(world: &World, torques: &[nalgebra::DVector<f64>]) -> Option<String> {
    torques.iter().enumerate().find_map(|(i, tau)| {
        let k = tau.iter().position(|t| !t.is_finite())?;
        Some(format!(
            "non-finite torque of joint {} of robot {} (its controller's output) at tick {} \
             (t = {:.3} s)",
            world.model().team.model(i).joints[k].name,
            i + 1,
            world.tick(),
            world.time_s()
        ))
    })
}
