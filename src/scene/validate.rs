//! The checks a scene must pass before a run starts. Each table checks its own keys next to
//! its `Default` (`Team::check`, `Physics::check`, the gains blocks' `check`, …); here they are
//! run in order under their table's name, and then the checks that need more than one table.
//! Each failure names the key and what was expected. (What needs the URDF or the graph —
//! reachability of the grasps by IK, the graph's connectivity and the followers' observer on
//! it — is checked when the run is set up: `setup`.)

use super::{ExternalShare, Feedforward, LeaderLayer, Scene, SceneError, TrajectoryKind};
use crate::checks::Checked;

/// The largest team a scene may ask for (its memory and time stay bounded; docs/limits.md
/// says how far the figures are measured).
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

type Check = Result<(), SceneError>;

fn err(s: &Scene, key: &str, msg: String) -> Check {
    Err(SceneError::new(&s.source, key, msg))
}

/// A table's own check, its refusal named under the table (`team` + `n` → `team.n`).
fn table(s: &Scene, name: &str, checked: Checked) -> Check {
    checked.or_else(|r| err(s, &format!("{name}.{}", r.field), r.expected))
}

/// Every check, in this order (the first failure is the one reported).
pub(super) fn validate(s: &Scene) -> Check {
    check_name(s)?;
    // Each table's own keys, in the file's order; the names are the `Scene` fields'.
    table(s, "physics", s.physics.check())?;
    table(s, "team", s.team.check())?;
    table(s, "object", s.object.check())?;
    table(s, "human", s.human.check())?;
    table(s, "graph", s.graph.check())?;
    table(s, "record", s.record.check())?;
    table(s, "trajectory", s.trajectory.check())?;
    table(s, "gains", s.gains.check())?;
    // What needs more than one table.
    check_duration(s)?;
    check_grasps(s)?;
    check_rates(s)?;
    check_modes(s)?;
    check_laws(s)?;
    Ok(())
}

/// Every law a scene names is one the process knows, the centralized one is the whole
/// team's, and every `[laws.<name>]` table is a known law's.
fn check_laws(s: &Scene) -> Check {
    use crate::control::laws::{CENTRALIZED, names};
    let known = names();
    let unknown = |key: &str, name: &str| {
        err(
            s,
            key,
            format!("no law named {name:?}; the laws: {known:?} (docs/controllers.md)"),
        )
    };
    if !known.contains(&s.team.law) {
        return unknown("team.law", &s.team.law);
    }
    for (k, r) in s.team.robots.iter().enumerate() {
        let Some(law) = &r.law else { continue };
        let key = format!("team.robots[{k}].law");
        if !known.contains(law) {
            return unknown(&key, law);
        }
        if (law == CENTRALIZED) != (s.team.law == CENTRALIZED) {
            return err(
                s,
                &key,
                "the centralized law runs the whole team or no robot: set `team.law = \
                 \"centralized\"` and no robot's own law"
                    .into(),
            );
        }
    }
    if let Some(name) = s.laws.keys().find(|n| !known.contains(n)) {
        return unknown(&format!("laws.{name}"), name);
    }
    Ok(())
}

/// The run's name: its default output folder.
fn check_name(s: &Scene) -> Check {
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
    Ok(())
}

/// The duration: positive, and between one step and `MAX_TICKS` steps of `physics.dt_s`.
fn check_duration(s: &Scene) -> Check {
    crate::checks::positive("duration_s", &s.duration_s)
        .or_else(|r| err(s, &r.field, r.expected))?;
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

/// The grasp points: each robot's and the human's inside the object, the robots' apart.
fn check_grasps(s: &Scene) -> Check {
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

/// Rates against the step: the recording's 3D rate, the momentum filter (28) stable.
fn check_rates(s: &Scene) -> Check {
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
