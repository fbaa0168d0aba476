//! The scalar signals recorded every tick. One function, [`Row::fill`], both names the
//! signals (first tick) and writes their values, so names and columns cannot drift apart. The
//! values are the world's state and the tick's [`TickSignals`] (computed once, in `sim`, and
//! reduced by the summary too).

use super::names::{self as n, per_robot as pr};
use crate::math::{Vec3, Vec6};
use crate::sim::signals::{LeaderSignals, TickSignals};
use crate::world::World;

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
    pub fn signal_names(world: &World, signals: &TickSignals, initial: &Vec3) -> Vec<String> {
        let mut r = Row {
            names: Some(vec![]),
            values: vec![],
        };
        r.fill(world, signals, &[], initial);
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
    /// step, the tick's signals and each robot's ‖τ_i‖ after saturation (`torque_norms`).
    pub fn fill(
        &mut self,
        world: &World,
        signals: &TickSignals,
        torque_norms: &[f64],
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
            let tn = torque_norms.get(i).copied().unwrap_or(0.0);
            self.fill_robot(world, signals, tn, i);
        }
        if let Some(l) = &signals.leader {
            self.fill_leader(l);
        }
        if let Some(c) = &signals.compare {
            self.fill_compare(c);
        }
        let res = signals.truth.newton_residual;
        self.put(|| n::NEWTON_FORCE.into(), res.fixed_rows::<3>(0).norm());
        self.put(|| n::NEWTON_MOMENT.into(), res.fixed_rows::<3>(3).norm());
    }

    /// Robot `i`'s signals (0-based; named 1-based).
    fn fill_robot(&mut self, world: &World, sig: &TickSignals, torque_norm: f64, i: usize) {
        let h = &world.state().grasp_wrenches[i];
        let r = i + 1;
        self.put6(&self.name(|| n::robot(r, pr::GRASP_WRENCH)), h);
        let (d, a) = sig.truth.separations[i];
        self.put(|| n::robot(r, pr::GRASP_SEPARATION), d);
        self.put(|| n::robot(r, pr::GRASP_ROTATION), a);
        self.put(|| n::robot(r, pr::TORQUE_NORM), torque_norm);
        let he = sig.human_est[i];
        let est = self.name(|| n::robot(r, pr::HUMAN_WRENCH_EST));
        for (k, c) in ["fx", "fy", "fz"].iter().enumerate() {
            self.put(|| n::axis(&est, c), he[k]);
        }
        self.put(
            || n::robot(r, pr::HUMAN_WRENCH_EST_ERROR),
            sig.human_est_error[i],
        );
        self.put(
            || n::robot(r, pr::INTERNAL_WRENCH_EST_ERROR),
            sig.internal_est_error[i],
        );
        self.put(
            || n::robot(r, pr::TRAJECTORY_EST_ERROR),
            sig.chi_est_error[i],
        );
        self.put(
            || n::robot(r, pr::INTERNAL_WRENCH),
            sig.internal_true[i].norm(),
        );
        if let Some(l) = &sig.law[i] {
            let parts = sig.chi_est_parts[i];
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
        let own = self.name(|| n::robot(r, pr::SIGNALS));
        for (name, v) in &sig.own[i] {
            self.put(|| format!("{own}/{name}"), *v);
        }
    }

    /// The leader's layer: π̂_h against π_h, I_c, the RLS, x_v and x_r,d, the LQT gains.
    fn fill_leader(&mut self, leader: &LeaderSignals) {
        let LeaderSignals {
            layer: l,
            pi_true: truth,
            x_v,
        } = leader;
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
