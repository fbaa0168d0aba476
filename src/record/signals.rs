//! The scalar signals recorded every tick. One function, [`Row::fill`], both names the
//! signals (first tick) and writes their values, so names and columns cannot drift apart.

use super::names::{self as n, per_robot as pr};
use crate::math::{Vec3, Vec6};
use crate::world::{Truth, World};

/// Per-tick quantities the run loop knows besides the world.
#[derive(Clone, Debug, Default)]
pub struct TickExtras {
    /// ‖τ_i‖ after saturation, per robot [N·m].
    pub torque_norms: Vec<f64>,
    /// Per robot: ^iĥ_h, ‖^iĥ_h − h_h‖, ‖ĥ_int,i − h_int,i‖, ‖^iχ̂_v − χ_v‖ and the true h_int,i
    /// (the truth of the step the agents' sensors saw).
    pub human_est: Vec<Vec6>,
    pub human_est_error: Vec<f64>,
    pub internal_est_error: Vec<f64>,
    pub chi_est_error: Vec<f64>,
    pub internal_true: Vec<Vec6>,
    /// Per robot: ‖^ix̂_v − x_v‖, ‖^iẋ̂_v − ẋ_v‖, ‖^iẍ̂_v − ẍ_v‖ (the parts of χ's error).
    pub chi_est_parts: Vec<[f64; 3]>,
    /// Per robot: the adaptive law's terms (`None` for the other low-level laws).
    pub law: Vec<Option<crate::control::agent::LawTerms>>,
    /// rapier vs analytic errors of this tick (`comanip compare`).
    pub compare: Option<crate::sim::compare::CompareTick>,
    /// The leader's shared-control layer, with the true π_h(t) beside its estimate.
    pub leader: Option<(
        crate::control::shared_control::SharedControlTelemetry,
        [f64; 9],
        Vec6,
    )>,
}

impl TickExtras {
    /// Takes this tick's estimates, effort and comparison from its report.
    pub fn observe(&mut self, r: &crate::sim::TickReport) {
        let e = &r.errors;
        self.human_est_error.clone_from(&e.human);
        self.internal_est_error.clone_from(&e.internal);
        self.chi_est_error.clone_from(&e.chi);
        self.human_est.clone_from(&e.human_est);
        self.internal_true.clone_from(&e.internal_true);
        self.chi_est_parts.clone_from(&e.chi_parts);
        // The columns are fixed at the start: a robot that has not answered yet (an agent in
        // its own process, in real time) keeps its previous terms.
        for (old, new) in self.law.iter_mut().zip(&e.law) {
            if new.is_some() {
                *old = *new;
            }
        }
        if let (Some(l), Some(chi)) = (&e.leader.leader, e.leader.chi_v) {
            self.leader = Some((l.clone(), r.seen.pi_true, chi[0]));
        }
        self.torque_norms.clone_from(&r.torque_norms);
        if r.compare.is_some() {
            self.compare.clone_from(&r.compare);
        }
    }

    /// Sizes the per-robot estimate signals for `n` robots (zeros).
    pub fn set_estimates(&mut self, n: usize) {
        self.human_est = vec![Vec6::zeros(); n];
        self.human_est_error = vec![0.0; n];
        self.internal_est_error = vec![0.0; n];
        self.chi_est_error = vec![0.0; n];
        self.internal_true = vec![Vec6::zeros(); n];
        self.chi_est_parts = vec![[0.0; 3]; n];
    }
}

/// One row of signals. With `names` set, each `put` also records the signal's name.
pub struct Row {
    pub names: Option<Vec<String>>,
    pub values: Vec<f64>,
}

impl Row {
    pub fn new() -> Row {
        Row {
            names: None,
            values: vec![],
        }
    }

    /// Names of the signals, in column order.
    pub fn signal_names(world: &World, extras: &TickExtras, initial: &Vec3) -> Vec<String> {
        let mut r = Row {
            names: Some(vec![]),
            values: vec![],
        };
        r.fill(world, &world.truth(), extras, initial);
        r.names.unwrap_or_default()
    }

    fn put(&mut self, name: impl FnOnce() -> String, v: f64) {
        if let Some(n) = &mut self.names {
            n.push(name());
        }
        self.values.push(v);
    }

    /// A name built only while the names are being collected (the first tick): the ticks
    /// after it allocate nothing for names.
    fn name(&self, f: impl FnOnce() -> String) -> String {
        if self.names.is_some() {
            f()
        } else {
            String::new()
        }
    }

    fn put3(&mut self, base: &str, v: &Vec3) {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            self.put(|| format!("{base}/{axis}"), v[k]);
        }
    }

    /// A wrench or twist as six series `{base}/{fx, fy, fz, mx, my, mz}`.
    fn put6(&mut self, base: &str, v: &Vec6) {
        for (k, c) in ["fx", "fy", "fz", "mx", "my", "mz"].iter().enumerate() {
            self.put(|| format!("{base}/{c}"), v[k]);
        }
    }

    /// Writes every signal of this tick (entity paths under `plots/`): the world after its
    /// step and that step's truth.
    pub fn fill(
        &mut self,
        world: &World,
        truth: &Truth,
        extras: &TickExtras,
        initial_position: &Vec3,
    ) {
        self.values.clear();
        let x = world.object_pose();
        let (v, w) = world.object_velocity();
        let p = x.translation.vector;
        self.put3(n::OBJECT_POSITION, &p);
        self.put(
            || n::OBJECT_DISPLACEMENT.into(),
            (p - initial_position).norm(),
        );
        self.put3(n::OBJECT_VELOCITY, &v);
        self.put3(n::OBJECT_ANGULAR_VELOCITY, &w);
        let (ph, _) = world.human_point();
        self.put3(n::HUMAN_POSITION, &ph);
        let hh = world.state().human_wrench;
        self.put3(n::HUMAN_FORCE, &Vec3::new(hh[0], hh[1], hh[2]));
        for i in 0..world.robots() {
            self.fill_robot(world, truth, extras, i);
        }
        if let Some((l, truth, x_v)) = &extras.leader {
            self.fill_leader(l, truth, x_v);
        }
        if let Some(c) = &extras.compare {
            self.fill_compare(c);
        }
        let res = truth.newton_residual;
        self.put(|| n::NEWTON_FORCE.into(), res.fixed_rows::<3>(0).norm());
        self.put(|| n::NEWTON_MOMENT.into(), res.fixed_rows::<3>(3).norm());
    }

    /// Robot `i`'s signals (0-based; named 1-based).
    fn fill_robot(&mut self, world: &World, truth: &Truth, extras: &TickExtras, i: usize) {
        let h = &world.state().grasp_wrenches[i];
        let r = i + 1;
        self.put6(&self.name(|| n::robot(r, pr::GRASP_WRENCH)), h);
        let (d, a) = truth.separations[i];
        self.put(|| n::robot(r, pr::GRASP_SEPARATION), d);
        self.put(|| n::robot(r, pr::GRASP_ROTATION), a);
        let tn = extras.torque_norms.get(i).copied().unwrap_or(0.0);
        self.put(|| n::robot(r, pr::TORQUE_NORM), tn);
        let he = extras.human_est.get(i).copied().unwrap_or_default();
        let est = self.name(|| n::robot(r, pr::HUMAN_WRENCH_EST));
        for (k, c) in ["fx", "fy", "fz"].iter().enumerate() {
            self.put(|| n::axis(&est, c), he[k]);
        }
        let at = |v: &Vec<f64>| v.get(i).copied().unwrap_or(0.0);
        self.put(
            || n::robot(r, pr::HUMAN_WRENCH_EST_ERROR),
            at(&extras.human_est_error),
        );
        self.put(
            || n::robot(r, pr::INTERNAL_WRENCH_EST_ERROR),
            at(&extras.internal_est_error),
        );
        self.put(
            || n::robot(r, pr::TRAJECTORY_EST_ERROR),
            at(&extras.chi_est_error),
        );
        let hi = extras.internal_true.get(i).copied().unwrap_or_default();
        self.put(|| n::robot(r, pr::INTERNAL_WRENCH), hi.norm());
        if let Some(Some(l)) = extras.law.get(i) {
            let parts = extras.chi_est_parts.get(i).copied().unwrap_or_default();
            let chi = self.name(|| n::robot(r, pr::TRAJECTORY_EST_ERROR));
            for (k, what) in ["pose", "velocity", "acceleration"].iter().enumerate() {
                self.put(|| n::axis(&chi, what), parts[k]);
            }
            let base = self.name(|| n::robot(r, pr::LAW));
            self.put6(&self.name(|| format!("{base}/s")), &l.s);
            self.put6(&self.name(|| format!("{base}/feedback")), &l.feedback);
            self.put6(&self.name(|| format!("{base}/du_f")), &l.du_f);
            self.put6(&self.name(|| format!("{base}/share")), &l.share);
            self.put(|| format!("{base}/kappa"), l.kappa);
        }
    }

    /// The leader's layer: π̂_h against π_h, I_c, the RLS, x_v and x_r,d, the LQT gains.
    fn fill_leader(
        &mut self,
        l: &crate::control::shared_control::SharedControlTelemetry,
        truth: &[f64; 9],
        x_v: &Vec6,
    ) {
        for (k, entry) in n::PI_ENTRIES.iter().enumerate() {
            self.put(|| n::axis(n::LEADER_PI_HAT, entry), l.pi_hat[k]);
            self.put(|| n::axis(n::LEADER_PI_TRUE, entry), truth[k]);
        }
        self.put(
            || n::LEADER_CONFIDENCE.into(),
            if l.confident { 1.0 } else { 0.0 },
        );
        self.put(|| n::LEADER_RLS_ERROR.into(), l.rls_error.min(1e9));
        self.put(|| n::LEADER_EXCITATION.into(), l.excitation);
        self.put(|| n::LEADER_U_V_NORM.into(), l.u_v.norm());
        self.put3(n::LEADER_X_V, &x_v.fixed_rows::<3>(0).into_owned());
        self.put3(n::LEADER_X_RD, &l.x_rd.fixed_rows::<3>(0).into_owned());
        for (j, axis) in ["x", "y", "z"].iter().enumerate() {
            self.put(
                || n::axis(n::LEADER_LQT_GAIN, &format!("pos_{axis}")),
                l.gains[j][0],
            );
            self.put(
                || n::axis(n::LEADER_LQT_GAIN, &format!("vel_{axis}")),
                l.gains[j][1],
            );
        }
    }

    /// rapier against the analytic engine (`comanip compare`).
    fn fill_compare(&mut self, c: &crate::sim::compare::CompareTick) {
        for (i, ((f, m), g)) in c
            .force_error
            .iter()
            .zip(&c.moment_error)
            .zip(&c.grasp_moment_error)
            .enumerate()
        {
            let r = i + 1;
            self.put(|| n::compare_robot(r, "force_error_N"), *f);
            self.put(|| n::compare_robot(r, "moment_error_Nm"), *m);
            self.put(|| n::compare_robot(r, "grasp_moment_error_Nm"), *g);
        }
        self.put(|| n::COMPARE_INTERNAL.into(), c.internal_error);
    }
}

impl Default for Row {
    fn default() -> Self {
        Row::new()
    }
}
