//! The names of the recorded signals (`plots/…`: `.rrd` entities and `metrics.csv` columns),
//! in one place: [`super::signals::Row::fill`] writes them, the viewer's layout
//! ([`super::blueprint`]) and `comanip report` ([`super::report`]) read them. Vectors are
//! `{base}/x, /y, /z`, wrenches `{base}/fx … /mz`.

/// Σ_h of the object: position [m], distance from the start [m], velocity [m/s], angular
/// velocity [rad/s].
pub const OBJECT_POSITION: &str = "plots/object/position";
pub const OBJECT_DISPLACEMENT: &str = "plots/object/displacement_m";
pub const OBJECT_VELOCITY: &str = "plots/object/velocity";
pub const OBJECT_ANGULAR_VELOCITY: &str = "plots/object/angular_velocity";
/// The human grasp point [m] and the human force [N].
pub const HUMAN_POSITION: &str = "plots/human/position";
pub const HUMAN_FORCE: &str = "plots/human/force";
/// The leader's layer: χ_v's pose x_v and x_r,d [m, rad], π̂_h and the true π_h
/// (`{base}/{d,k,kp}_{x,y,z}`), I_c, the RLS error [N] and excitation, ‖u_v‖, the LQT gains.
pub const LEADER_X_V: &str = "plots/leader/x_v";
pub const LEADER_X_RD: &str = "plots/leader/x_rd";
pub const LEADER_PI_HAT: &str = "plots/leader/pi_hat";
pub const LEADER_PI_TRUE: &str = "plots/leader/pi_true";
pub const LEADER_CONFIDENCE: &str = "plots/leader/confidence";
pub const LEADER_RLS_ERROR: &str = "plots/leader/rls_error_N";
pub const LEADER_EXCITATION: &str = "plots/leader/excitation";
pub const LEADER_U_V_NORM: &str = "plots/leader/u_v_norm";
pub const LEADER_LQT_GAIN: &str = "plots/leader/lqt_gain";
/// The names of π_h's nine entries, in order ([d; k; K p_h,d]).
pub const PI_ENTRIES: [&str; 9] = [
    "d_x", "d_y", "d_z", "k_x", "k_y", "k_z", "kp_x", "kp_y", "kp_z",
];
/// The object's Newton–Euler residual: force [N] and moment [N·m].
pub const NEWTON_FORCE: &str = "plots/newton/residual_force_N";
pub const NEWTON_MOMENT: &str = "plots/newton/residual_moment_Nm";
/// The rapier vs analytic comparison's worst internal-wrench error [N].
pub const COMPARE_INTERNAL: &str = "plots/compare/internal_error_N";

/// Per-robot signals, under [`robot`].
pub mod per_robot {
    /// The grasp wrench h_i at Σ_h [N; N·m] (`/fx … /mz`).
    pub const GRASP_WRENCH: &str = "grasp_wrench";
    /// The grasp's separation [m] and rotation [rad] (the fixed joint's violation).
    pub const GRASP_SEPARATION: &str = "grasp_separation_m";
    pub const GRASP_ROTATION: &str = "grasp_rotation_rad";
    /// ‖τ_i‖ after saturation [N·m, N mixed].
    pub const TORQUE_NORM: &str = "torque_norm";
    /// ^iĥ_h's force (`/fx, /fy, /fz`) [N] and ‖^iĥ_h − h_h‖ [N].
    pub const HUMAN_WRENCH_EST: &str = "human_wrench_est";
    pub const HUMAN_WRENCH_EST_ERROR: &str = "human_wrench_est_error_N";
    /// ‖ĥ_int,i − h_int,i‖ and ‖h_int,i‖ [N, N·m mixed].
    pub const INTERNAL_WRENCH_EST_ERROR: &str = "internal_wrench_est_error_N";
    pub const INTERNAL_WRENCH: &str = "internal_wrench_N";
    /// ‖^iχ̂_v − χ_v‖ and its parts (`/pose`, `/velocity`, `/acceleration`).
    pub const TRAJECTORY_EST_ERROR: &str = "trajectory_est_error";
    /// The adaptive law's terms (`/s`, `/feedback`, `/du_f`, `/share`, `/kappa`).
    pub const LAW: &str = "law";
    /// A law's own declared signals (`/<name>`, in its units; `Telemetry::signals`).
    pub const SIGNALS: &str = "signals";
}

/// `plots/robot_{r}/{signal}` (`r` 1-based, as in the paper).
pub fn robot(r: usize, signal: &str) -> String {
    format!("plots/robot_{r}/{signal}")
}

/// `plots/compare/robot_{r}/{signal}`.
pub fn compare_robot(r: usize, signal: &str) -> String {
    format!("plots/compare/robot_{r}/{signal}")
}

/// `{base}/{axis}` (x, y, z, or fx … mz).
pub fn axis(base: &str, axis: &str) -> String {
    format!("{base}/{axis}")
}
