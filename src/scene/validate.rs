//! The checks a scene must pass before a run starts. Each failure names the key and what
//! was expected. (Reachability of the grasps is checked when the world is built, by IK.)

use super::{Scene, SceneError};
use crate::control::graph::Graph;

pub(super) fn validate(s: &Scene) -> Result<(), SceneError> {
    let err = |key: &str, msg: String| Err(SceneError::new(&s.source, key, msg));
    let positive = |key: &str, v: f64| -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            err(key, format!("expected a finite number > 0, found {v}"))
        }
    };
    positive("duration_s", s.duration_s)?;
    positive("physics.dt_s", s.physics.dt_s)?;
    if s.team.n < 2 {
        return err(
            "team.n",
            format!("expected at least 2 robots, found {}", s.team.n),
        );
    }
    if s.team.leader < 1 || s.team.leader > s.team.n {
        return err(
            "team.leader",
            format!(
                "expected a robot between 1 and {} (1-based), found {}",
                s.team.n, s.team.leader
            ),
        );
    }
    if s.team.formation.kind != "ring" {
        return err(
            "team.formation.kind",
            format!("expected \"ring\", found {:?}", s.team.formation.kind),
        );
    }
    positive("team.formation.standoff_m", s.team.formation.standoff_m)?;
    positive("object.mass_kg", s.object.mass_kg)?;
    positive("object.radius_m", s.object.radius_m)?;
    positive("object.height_m", s.object.height_m)?;
    if !s.team.grasps_m.is_empty() && s.team.grasps_m.len() != s.team.n {
        return err(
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
                &format!("team.grasps_m[{k}]"),
                format!(
                    "grasp point {g:?} is outside the object (a cylinder of radius {} m and height {} m centred on its frame)",
                    s.object.radius_m, s.object.height_m
                ),
            );
        }
    }
    if !inside(&s.human.grasp_point_m) {
        return err(
            "human.grasp_point_m",
            format!("{:?} is outside the object", s.human.grasp_point_m),
        );
    }
    for (key, sch) in [
        ("human.stiffness.x", &s.human.stiffness.x),
        ("human.stiffness.y", &s.human.stiffness.y),
        ("human.stiffness.z", &s.human.stiffness.z),
        ("human.damping.x", &s.human.damping.x),
        ("human.damping.y", &s.human.damping.y),
        ("human.damping.z", &s.human.damping.z),
    ] {
        if let Some(p) = sch.problem() {
            return err(key, p);
        }
    }
    let graph = Graph::from_spec(&s.graph, s.team.n, s.team.leader - 1)
        .map_err(|(key, msg)| SceneError::new(&s.source, key, msg))?;
    positive("gains.observer_bandwidth", s.gains.observer_bandwidth)?;
    // The followers' observer (39) is integrated explicitly: its fastest mode, μ₁ λ_max(H) k₃,
    // must stay well inside the explicit-Euler limit 2/dt.
    let (lmin, lmax) = graph.pinned_laplacian_range(s.team.leader - 1);
    let k3 =
        crate::control::trajectory_observer::triple_integrator_p_inv(s.gains.observer_bandwidth)
            [(2, 2)];
    let h = s.physics.dt_s / crate::control::trajectory_observer::SUBSTEPS as f64;
    let fastest = s.gains.mu1 * lmax * k3 * h;
    if fastest > 1.5 {
        return err(
            "gains.observer_bandwidth",
            format!(
                "the followers' observer would be unstable at its substep {h} s: μ₁·λ_max(H)·k₃·h = {fastest:.2} > 1.5 \
                 (λ_max(H) = {lmax:.2} for this graph); lower gains.observer_bandwidth or gains.mu1"
            ),
        );
    }
    if s.gains.mu1 * lmin < 0.5 {
        return err(
            "gains.mu1",
            format!(
                "μ₁·λ_min(H) = {:.3} < 0.5: the followers' observer (39) is not guaranteed to converge",
                s.gains.mu1 * lmin
            ),
        );
    }
    if !(0.0..1.0).contains(&s.graph.loss_probability) {
        return err(
            "graph.loss_probability",
            format!(
                "expected a probability in [0, 1), found {}",
                s.graph.loss_probability
            ),
        );
    }
    if !matches!(s.physics.engine.as_str(), "rapier" | "analytic") {
        return err(
            "physics.engine",
            format!(
                "expected \"rapier\" or \"analytic\", found {:?}",
                s.physics.engine
            ),
        );
    }
    if s.physics.substeps < 1 {
        return err("physics.substeps", "expected at least 1".into());
    }
    if s.physics.pgs_iterations < 1 {
        return err("physics.pgs_iterations", "expected at least 1".into());
    }
    if s.physics.joint_friction.is_nan() || s.physics.joint_friction < 0.0 {
        return err("physics.joint_friction", "expected a number ≥ 0".into());
    }
    if !(s.record.rate_3d_hz > 0.0 && s.record.rate_3d_hz <= 1.0 / s.physics.dt_s + 1e-9) {
        return err(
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
            return err(key, "expected finite gains ≥ 0".into());
        }
    }
    Ok(())
}
