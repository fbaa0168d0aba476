//! The checks a scene must pass before a run starts. Each failure names the key and what
//! was expected. (What needs the URDF or the graph — reachability of the grasps by IK, the graph's
//! connectivity and the followers' observer on it — is checked when the run is set up:
//! `setup`.)

use super::{ExternalShare, Feedforward, LeaderLayer, Scene, SceneError, TrajectoryKind};

/// The largest team a scene may ask for (its memory and time stay bounded; the figures are
/// measured up to 24 robots: docs/limits.md).
pub const MAX_TEAM: usize = 64;
/// The physics step's range [s].
pub const MIN_DT_S: f64 = 1e-5;
pub const MAX_DT_S: f64 = 0.1;
/// The most steps of one run (about 28 simulated hours at 1 kHz).
pub const MAX_TICKS: f64 = 1e8;
/// Upper bounds on the solver's substeps and PGS iterations (their cost is linear in both).
pub const MAX_SUBSTEPS: usize = 64;
pub const MAX_PGS_ITERATIONS: usize = 1000;
/// The longest message delay [ticks] (messages in flight are held in memory).
pub const MAX_DELAY_TICKS: usize = 10_000;
/// The least distance between two robots' grasp points [m].
pub const MIN_GRASP_SPACING_M: f64 = 0.05;
/// Upper bound on `gains.observer_bandwidth` [rad/s] (its Riccati weights grow as ω⁶).
pub const MAX_OBSERVER_BANDWIDTH: f64 = 1e3;

type Check = Result<(), SceneError>;

fn err(s: &Scene, key: &str, msg: String) -> Check {
    Err(SceneError::new(&s.source, key, msg))
}

fn positive(s: &Scene, key: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        err(s, key, format!("expected a finite number > 0, found {v}"))
    }
}

/// Every check, in this order (the first failure is the one reported).
pub(super) fn validate(s: &Scene) -> Check {
    check_name_and_duration(s)?;
    check_team(s)?;
    check_grasps(s)?;
    check_human_schedules(s)?;
    check_graph(s)?;
    check_physics_and_record(s)?;
    check_modes(s)?;
    check_gains(s)?;
    check_filters(s)?;
    check_gain_vectors(s)?;
    Ok(())
}

/// The run's name (its default output folder), duration and step, within the bounds that keep its memory and time bounded.
fn check_name_and_duration(s: &Scene) -> Check {
    // The name is the default output folder under runs/: a plain folder name only.
    if s.name.is_empty()
        || s.name == "."
        || s.name == ".."
        || s.name
            .chars()
            .any(|c| c == '/' || c == '\\' || c.is_control())
    {
        return err(
            s,
            "name",
            format!(
                "expected a plain folder name (no '/', '\\', control characters, '.' or '..'), \
                 found {:?}",
                s.name
            ),
        );
    }
    positive(s, "duration_s", s.duration_s)?;
    positive(s, "physics.dt_s", s.physics.dt_s)?;
    // Bounds that keep a run's memory and time bounded (each named in the message).
    if !(MIN_DT_S..=MAX_DT_S).contains(&s.physics.dt_s) {
        return err(
            s,
            "physics.dt_s",
            format!(
                "expected a step in [{MIN_DT_S}, {MAX_DT_S}] s, found {:?}",
                s.physics.dt_s
            ),
        );
    }
    let ticks = s.duration_s / s.physics.dt_s;
    if !(1.0..=MAX_TICKS).contains(&ticks.round()) {
        return err(
            s,
            "duration_s",
            format!(
                "expected between one step (physics.dt_s = {:?} s) and {MAX_TICKS:e} steps, found \
                 {:?} s ({ticks:.3e} steps)",
                s.physics.dt_s, s.duration_s
            ),
        );
    }
    Ok(())
}

/// The team: its size, the leader, the formation and the grasp points (each robot's and the human's, inside the object and apart).
fn check_team(s: &Scene) -> Check {
    if s.team.n > MAX_TEAM {
        return err(
            s,
            "team.n",
            format!("expected at most {MAX_TEAM} robots, found {}", s.team.n),
        );
    }
    if s.team.n < 2 {
        return err(
            s,
            "team.n",
            format!("expected at least 2 robots, found {}", s.team.n),
        );
    }
    if s.team.leader < 1 || s.team.leader > s.team.n {
        return err(
            s,
            "team.leader",
            format!(
                "expected a robot between 1 and {} (1-based), found {}",
                s.team.n, s.team.leader
            ),
        );
    }
    positive(s, "team.formation.standoff_m", s.team.formation.standoff_m)?;
    if !s.team.formation.phase_deg.is_finite() {
        return err(
            s,
            "team.formation.phase_deg",
            format!(
                "expected a finite angle, found {}",
                s.team.formation.phase_deg
            ),
        );
    }
    positive(s, "object.mass_kg", s.object.mass_kg)?;
    positive(s, "object.radius_m", s.object.radius_m)?;
    positive(s, "object.height_m", s.object.height_m)?;
    Ok(())
}

/// The grasp points: one per robot, each inside the object and apart, and the human's.
fn check_grasps(s: &Scene) -> Check {
    if !s.team.grasps_m.is_empty() && s.team.grasps_m.len() != s.team.n {
        return err(
            s,
            "team.grasps_m",
            format!(
                "expected {} grasp points (team.n), found {}",
                s.team.n,
                s.team.grasps_m.len()
            ),
        );
    }
    let inside = |p: &[f64; 3]| {
        let tol = 1e-9;
        (p[0] * p[0] + p[1] * p[1]).sqrt() <= s.object.radius_m + tol
            && p[2].abs() <= 0.5 * s.object.height_m + tol
    };
    for (k, g) in s.team.grasps_m.iter().enumerate() {
        if !inside(g) {
            return err(
                s,
                &format!("team.grasps_m[{k}]"),
                format!(
                    "grasp point {g:?} is outside the object (a cylinder of radius {} m and height {} m centred on its frame)",
                    s.object.radius_m, s.object.height_m
                ),
            );
        }
    }
    // Two robots cannot hold the object at one point (their grippers would overlap).
    let points = s.grasp_points();
    for (a, pa) in points.iter().enumerate() {
        for (b, pb) in points.iter().enumerate().skip(a + 1) {
            let d = ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2))
                .sqrt();
            if d.is_nan() || d < MIN_GRASP_SPACING_M {
                return err(
                    s,
                    "team.grasps_m",
                    format!(
                        "robots {} and {} grasp {d:.3} m apart (at least {MIN_GRASP_SPACING_M} m)",
                        a + 1,
                        b + 1
                    ),
                );
            }
        }
    }
    if !inside(&s.human.grasp_point_m) {
        return err(
            s,
            "human.grasp_point_m",
            format!("{:?} is outside the object", s.human.grasp_point_m),
        );
    }
    Ok(())
}

/// The human's stiffness and damping schedules.
fn check_human_schedules(s: &Scene) -> Check {
    for (key, sch) in [
        ("human.stiffness.x", &s.human.stiffness.x),
        ("human.stiffness.y", &s.human.stiffness.y),
        ("human.stiffness.z", &s.human.stiffness.z),
        ("human.damping.x", &s.human.damping.x),
        ("human.damping.y", &s.human.damping.y),
        ("human.damping.z", &s.human.damping.z),
    ] {
        if let Some(p) = sch.problem() {
            return err(s, key, p);
        }
    }
    Ok(())
}

/// The channel (the graph itself, and the followers' observer (39) on it, are checked where
/// the graph is built: `setup`).
fn check_graph(s: &Scene) -> Check {
    if s.graph.delay_ticks > MAX_DELAY_TICKS {
        return err(
            s,
            "graph.delay_ticks",
            format!(
                "expected at most {MAX_DELAY_TICKS} ticks, found {}",
                s.graph.delay_ticks
            ),
        );
    }
    positive(
        s,
        "gains.observer_bandwidth",
        s.gains.follower.observer_bandwidth,
    )?;
    if s.gains.follower.observer_bandwidth > MAX_OBSERVER_BANDWIDTH {
        return err(
            s,
            "gains.observer_bandwidth",
            format!(
                "expected at most {MAX_OBSERVER_BANDWIDTH} rad/s, found {}",
                s.gains.follower.observer_bandwidth
            ),
        );
    }
    if !(0.0..1.0).contains(&s.graph.loss_probability) {
        return err(
            s,
            "graph.loss_probability",
            format!(
                "expected a probability in [0, 1), found {}",
                s.graph.loss_probability
            ),
        );
    }
    Ok(())
}

/// The consensus's order, the solver's settings and the recording's rate.
fn check_physics_and_record(s: &Scene) -> Check {
    if !(1..=2).contains(&s.gains.wrench.consensus_order) {
        return err(
            s,
            "gains.consensus_order",
            format!(
                "expected 1 ((35) as written) or 2 (a second consensus stage), found {}",
                s.gains.wrench.consensus_order
            ),
        );
    }
    if !(1..=MAX_SUBSTEPS).contains(&s.physics.substeps) {
        return err(
            s,
            "physics.substeps",
            format!("expected 1 to {MAX_SUBSTEPS}, found {}", s.physics.substeps),
        );
    }
    if !(1..=MAX_PGS_ITERATIONS).contains(&s.physics.pgs_iterations) {
        return err(
            s,
            "physics.pgs_iterations",
            format!(
                "expected 1 to {MAX_PGS_ITERATIONS}, found {}",
                s.physics.pgs_iterations
            ),
        );
    }
    if !(s.record.rate_3d_hz > 0.0 && s.record.rate_3d_hz <= 1.0 / s.physics.dt_s + 1e-9) {
        return err(
            s,
            "record.rate_3d_hz",
            format!(
                "expected a rate in (0, {}] Hz (one frame per tick at most)",
                1.0 / s.physics.dt_s
            ),
        );
    }
    for (key, v) in [
        ("gains.hold.kp", &s.gains.hold.kp),
        ("gains.hold.kd", &s.gains.hold.kd),
    ] {
        if v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return err(s, key, "expected finite gains ≥ 0".into());
        }
    }
    Ok(())
}

/// Settings that only make sense together (a filter of one mode, the exosystem feedforward on a pure circle).
fn check_modes(s: &Scene) -> Check {
    if s.gains.adaptive.human_share_filter_s > 0.0
        && s.gains.adaptive.external_share != ExternalShare::Model
    {
        return err(
            s,
            "gains.human_share_filter_s",
            format!(
                "applies to gains.external_share = \"model\" only (the measured share already \
                 holds ^iĥ_h), found external_share = \"{}\"",
                s.gains.adaptive.external_share
            ),
        );
    }
    if s.trajectory.kind == TrajectoryKind::Circle {
        positive(s, "trajectory.radius_m", s.trajectory.radius_m)?;
        positive(s, "trajectory.period_s", s.trajectory.period_s)?;
    }
    if !s.trajectory.ramp_s.is_finite() || s.trajectory.ramp_s < 0.0 {
        return err(
            s,
            "trajectory.ramp_s",
            format!("expected a finite time ≥ 0, found {}", s.trajectory.ramp_s),
        );
    }
    if s.team.leader_layer == LeaderLayer::SharedControl
        && s.gains.leader.lqt_feedforward == Feedforward::Exosystem
        && s.trajectory.kind == TrajectoryKind::Circle
        && s.trajectory.ramp_s > 0.0
    {
        return err(
                s,
            "gains.lqt_feedforward",
            "the exosystem feedforward needs a pure circle: set trajectory.ramp_s = 0 or use \"quasi_static\"".into(),
        );
    }
    Ok(())
}

/// The gains: each in its range, finite, the shorthands under their own key first.
fn check_gains(s: &Scene) -> Check {
    for (key, v) in [
        ("team.object_model_error", s.team.object_model_error),
        ("gains.robot_model_error", s.gains.robot_model_error),
    ] {
        if !(0.0..0.5).contains(&v) {
            return err(
                s,
                key,
                format!("expected a relative error in [0, 0.5), found {v}"),
            );
        }
    }
    // Each gains block checks its own keys' ranges (next to its Default).
    for checked in [
        s.gains.wrench.check(),
        s.gains.follower.check(),
        s.gains.leader.check(),
        s.gains.adaptive.check(),
    ] {
        if let Err(r) = checked {
            return err(s, &format!("gains.{}", r.field), r.expected);
        }
    }
    positive(s, "record.estimate_band_N", s.record.estimate_band_N)?;
    for (key, v) in [
        ("physics.joint_friction", s.physics.joint_friction),
        (
            "human.initial_estimate_error",
            s.human.initial_estimate_error,
        ),
    ] {
        if !v.is_finite() || v < 0.0 {
            return err(s, key, format!("expected a finite number ≥ 0, found {v}"));
        }
    }
    Ok(())
}

/// The momentum filter (28) stable at the step, the RLS's forgetting factor (15) in range.
fn check_filters(s: &Scene) -> Check {
    if s.gains.wrench.k_theta * s.physics.dt_s >= 1.0 {
        return err(
            s,
            "gains.k_theta",
            format!(
                "K_θ·dt = {} ≥ 1 makes the explicit momentum filter oscillate; keep K_θ < {} 1/s",
                s.gains.wrench.k_theta * s.physics.dt_s,
                1.0 / s.physics.dt_s
            ),
        );
    }
    if !(s.gains.leader.lambda > 0.0 && s.gains.leader.lambda <= 1.0) {
        return err(
            s,
            "gains.lambda",
            format!(
                "expected a forgetting factor in (0, 1], found {}",
                s.gains.leader.lambda
            ),
        );
    }
    Ok(())
}

/// The vector gains and the Section 5 shorthands: every entry finite and in its range.
fn check_gain_vectors(s: &Scene) -> Check {
    // The Section 5 shorthands (already written into m_v and q_rd) under their own key first.
    for (key, v) in [
        ("gains.q_rp", s.gains.leader.q_rp),
        ("gains.q_ro", s.gains.leader.q_ro),
        ("gains.m_vp", s.gains.leader.m_vp),
        ("gains.m_vo", s.gains.leader.m_vo),
    ] {
        if let Some(v) = v {
            positive(s, key, v)?;
        }
    }
    // Vectors of gains: every entry finite and ≥ 0; positions: finite.
    for (key, values) in [
        ("gains.d_v", &s.gains.leader.d_v[..]),
        ("gains.q_rd", &s.gains.leader.q_rd[..]),
    ] {
        if let Some(v) = values.iter().find(|v| !v.is_finite() || **v < 0.0) {
            return err(s, key, format!("expected finite entries ≥ 0, found {v}"));
        }
    }
    for (key, values) in [
        ("human.desired_position_m", &s.human.desired_position_m[..]),
        ("human.grasp_point_m", &s.human.grasp_point_m[..]),
        ("trajectory.centre_m", &s.trajectory.centre_m[..]),
        ("object.position_m", &s.object.position_m[..]),
        ("object.rpy_rad", &s.object.rpy_rad[..]),
        ("team.ik_seed", &s.team.ik_seed[..]),
    ] {
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return err(s, key, format!("expected finite numbers, found {v}"));
        }
    }
    for (k, m) in s.gains.leader.m_v.iter().enumerate() {
        positive(s, &format!("gains.m_v[{k}]"), *m)?;
    }
    Ok(())
}
