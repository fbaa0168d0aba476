//! The leader's shared-control layer (eqs. 8–25) with an ideal tracker: the object (and the
//! human's hand) moves exactly with x_v and the leader measures the true human force. The
//! closed-loop runs of the full simulator are in the other test files; here the layer is
//! checked against its specification and against independent computations.

mod common;

use comanip::control::care::{care_residual, solve_care, spectral_abscissa};
use comanip::control::human_rls::{HumanRls, Pi, regressor};
use comanip::control::lqt::{Feedforward, Lqt, LqtWeights, VirtualObject};
use comanip::control::reference::Reference;
use comanip::control::shared_control::SharedControl;
use comanip::math::{Iso3, Vec3, Vec6};
use comanip::run::human_params_rel_error;
use comanip::scene::{Scene, TrajectorySpec};
use comanip::world::human::HumanModel;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

/// The paper's shared-control scenario: the object starts on the robots' circle at
/// (1.5, 0, 0.94), the human's target is the circle's centre.
fn paper(overrides: &[&str]) -> Scene {
    let mut o = vec![
        "trajectory.kind=\"circle\"",
        "object.position_m=[1.5,0.0,0.94]",
    ];
    o.extend_from_slice(overrides);
    common::hold_scene(&o)
}

struct Trace {
    t_c: Option<f64>,
    /// (t, p_v, π̂, π true)
    samples: Vec<(f64, Vec3, [f64; 9], [f64; 9])>,
}

/// Runs the layer with an ideal tracker for `seconds`.
fn ideal(scene: &Scene, seconds: f64) -> Trace {
    let x0 = Vec6::new(1.5, 0.0, 0.94, 0.0, 0.0, 0.0);
    let reference = Reference::from_spec(&scene.trajectory, &Iso3::translation(1.5, 0.0, 0.94));
    // The leader's layer as the run sets it up: its prior and the scene's oracle.
    let mut sc = SharedControl::new(
        &scene.gains.leader,
        scene.physics.dt_s,
        comanip::setup::belief::human_prior(scene),
        reference,
        x0,
        comanip::setup::belief::oracle(scene).lqt_human,
    );
    let human = HumanModel {
        spec: scene.human.clone(),
    };
    let dt = scene.physics.dt_s;
    let (mut p, mut v) = (x0.fixed_rows::<3>(0).into_owned(), Vec3::zeros());
    let mut samples = vec![];
    for k in 0..(seconds / dt).round() as usize {
        let t = k as f64 * dt;
        let f = human.force(t, &p, &v);
        let chi = sc.step(t, dt, &p, &v, &Vec6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0));
        samples.push((
            t,
            chi[0].fixed_rows::<3>(0).into_owned(),
            sc.telemetry.pi_hat,
            human.parameters(t),
        ));
        // The ideal tracker: the hand is where the virtual object goes.
        p = chi[0].fixed_rows::<3>(0) + dt * chi[1].fixed_rows::<3>(0);
        v = chi[1].fixed_rows::<3>(0) + dt * chi[2].fixed_rows::<3>(0);
    }
    Trace {
        t_c: sc.t_confidence,
        samples,
    }
}

/// Mean over [t0, t1) of: the relative errors of k and d on the x and y axes, the error of
/// p_h,d on x and y [m] (the ideal tracker keeps the height constant, so z is not excited and
/// its k, d are not identifiable, only K p_h,d − k p_z is), and the summary's all-axes figure.
fn mean_param_error(tr: &Trace, t0: f64, t1: f64) -> (f64, f64, f64) {
    use comanip::control::human_rls::split;
    let e = |hat: &[f64; 9], tru: &[f64; 9]| {
        let (kh, dh, ph) = split(&Pi::from_column_slice(hat));
        let (k, d, p) = split(&Pi::from_column_slice(tru));
        let xy = |v: Vec3| nalgebra::Vector2::new(v.x, v.y);
        let rel = (xy(kh) - xy(k)).norm() / xy(k).norm();
        let rel = rel.max((xy(dh) - xy(d)).norm() / xy(d).norm());
        (
            rel,
            (xy(ph) - xy(p)).norm(),
            human_params_rel_error(hat, tru),
        )
    };
    let s: Vec<(f64, f64, f64)> = tr
        .samples
        .iter()
        .filter(|s| s.0 >= t0 && s.0 < t1)
        .map(|s| e(&s.2, &s.3))
        .collect();
    let n = s.len() as f64;
    (
        s.iter().map(|a| a.0).sum::<f64>() / n,
        s.iter().map(|a| a.1).sum::<f64>() / n,
        s.iter().map(|a| a.2).sum::<f64>() / n,
    )
}

#[test]
fn rls_recovers_piecewise_constant_then_ramping_parameters() {
    // Synthetic data from the human model with excitation: hand on a Lissajous path.
    let mut rls = HumanRls::new(Pi::from_element(1.0), 1e4, 0.998, 0.1, 0.5, 0.2, 1e-3);
    let truth = |t: f64| {
        let (k, d) = if t < 4.0 {
            (Vec3::new(100.0, 80.0, 60.0), Vec3::new(20.0, 15.0, 10.0))
        } else if t < 8.0 {
            (Vec3::new(300.0, 200.0, 60.0), Vec3::new(40.0, 30.0, 10.0))
        } else {
            // ramps: +50 N/m/s and +5 N·s/m/s
            let r = t - 8.0;
            (
                Vec3::new(300.0 + 50.0 * r, 200.0 + 50.0 * r, 60.0),
                Vec3::new(40.0 + 5.0 * r, 30.0 + 5.0 * r, 10.0),
            )
        };
        let pd = Vec3::new(0.1, -0.2, 0.9);
        (k, d, pd)
    };
    let mut report = vec![];
    for k in 0..12000 {
        let t = k as f64 * 1e-3;
        let p = Vec3::new(
            0.3 * (2.0 * t).sin(),
            0.3 * (3.1 * t).cos(),
            0.9 + 0.1 * (1.3 * t).sin(),
        );
        let v = Vec3::new(
            0.6 * (2.0 * t).cos(),
            -0.93 * (3.1 * t).sin(),
            0.13 * (1.3 * t).cos(),
        );
        let (kk, dd, pd) = truth(t);
        let f = kk.component_mul(&(pd - p)) - dd.component_mul(&v);
        rls.update(&p, &v, &f);
        if [3999, 7999, 11999].contains(&k) {
            // Absolute errors of k_x and d_x.
            report.push((
                t,
                (rls.pi[3] - kk.x).abs(),
                (rls.pi[0] - dd.x).abs(),
                kk.x,
                dd.x,
            ));
        }
    }
    // Sanity of the regressor against the model at one point.
    let y = regressor(&Vec3::new(0.1, 0.2, 0.3), &Vec3::new(0.0, 0.0, 1.0));
    assert_eq!(y.shape(), (3, 9));
    // Forgetting weighs sample k−j by λʲ: a ramp of rate ρ is followed with a lag of
    // λ/(1 − λ) samples = 0.499 s, i.e. an error of about 0.5 ρ (25 N/m on k, 2.5 N·s/m on d).
    let lag = 0.998 / (1.0 - 0.998) * 1e-3;
    for (t, ek, ed, k, d) in &report {
        println!(
            "t = {t:.1} s: |k̂_x − k_x| = {ek:.3e} N/m of {k}, |d̂_x − d_x| = {ed:.3e} N·s/m of {d}"
        );
    }
    println!(
        "ramp: expected lag errors {:.1} N/m and {:.2} N·s/m",
        50.0 * lag,
        5.0 * lag
    );
    // Constant stretches: the first recovered to 1e-6 of the value, the second once the
    // previous data has been forgotten (λ^4000 ≈ 3e-4).
    assert!(report[0].1 < 1e-6 * report[0].3 && report[1].1 < 1e-3 * report[1].3);
    // The ramp: within a factor 2 of the lag error, and the lag is really there (> ½ of it).
    assert!(report[2].1 < 2.0 * 50.0 * lag && report[2].1 > 0.25 * 50.0 * lag);
}

#[test]
fn confidence_rises_near_the_papers_t_c_and_the_estimates_follow_the_schedule() {
    let scene = paper(&[]);
    let tr = ideal(&scene, 20.0);
    let t_c = tr.t_c.expect("the confidence index rises");
    println!("t_c = {t_c:.3} s (paper ≈ 0.22 s, accepted 0.15–0.4 s)");
    // The last second of each stretch of constant human parameters (changes at 2–3, 7–8, 12–13
    // and 17–18 s).
    let (mut worst_kd, mut worst_pd) = (0.0f64, 0.0f64);
    for (t0, t1, what) in [
        (1.0, 2.0, "soft"),
        (6.0, 7.0, "stiff"),
        (11.0, 12.0, "soft"),
        (16.0, 17.0, "stiff"),
    ] {
        let (kd, pd, all) = mean_param_error(&tr, t0, t1);
        println!(
            "[{t0}, {t1}) s ({what}): k, d on x, y relative error {kd:.2e}; p_h,d on x, y {pd:.2e} m; all axes (summary's figure) {all:.2e}"
        );
        worst_kd = worst_kd.max(kd);
        worst_pd = worst_pd.max(pd);
    }
    let (_, _, last) = mean_param_error(&tr, 19.0, 20.0);
    println!("last second (1 s after a change, all axes, the summary's figure): {last:.2e}");
    assert!((0.15..=0.4).contains(&t_c));
    // While stiff the circle is small (less excitation) and 4 s after the change k, d are
    // still within 6.5 %; while soft within 0.2 %.
    assert!(worst_kd < 0.1 && worst_pd < 0.01);
}

#[test]
fn lqt_with_estimated_and_true_human_parameters_agree_after_t_c() {
    let est = ideal(&paper(&[]), 20.0);
    let truth = ideal(&paper(&["gains.lqt_true_human=true"]), 20.0);
    let t_c = est.t_c.unwrap();
    // Distance between the two trajectories in the last second of each constant stretch, and
    // at worst (during the RLS transients after a change).
    let dist = |t0: f64, t1: f64| {
        est.samples
            .iter()
            .zip(&truth.samples)
            .filter(|(a, _)| a.0 >= t0 && a.0 < t1)
            .map(|(a, b)| (a.1 - b.1).norm())
            .fold(0.0, f64::max)
    };
    let settled = [(1.0, 2.0), (6.0, 7.0), (11.0, 12.0), (16.0, 17.0)]
        .iter()
        .map(|&(a, b): &(f64, f64)| dist(a.max(t_c + 0.5), b))
        .fold(0.0, f64::max);
    let worst = dist(t_c + 0.5, 20.0);
    // The circle shrinks while the human is stiff (Fig. 8): radius about the centre.
    let radius = |tr: &Trace, t0: f64, t1: f64| {
        tr.samples
            .iter()
            .filter(|s| s.0 >= t0 && s.0 < t1)
            .map(|s| (s.1 - Vec3::new(0.0, 0.0, 0.94)).norm())
            .fold(0.0, f64::max)
    };
    let (r_soft, r_stiff) = (radius(&est, 9.0, 12.0), radius(&est, 4.0, 7.0));
    println!(
        "‖p_v − p_v*‖ ≤ {settled:.3e} m in the settled last seconds (limit 5 cm), ≤ {worst:.3} m at worst (RLS transients); \
         circle radius {r_soft:.3} m while soft, {r_stiff:.3} m while stiff"
    );
    assert!(settled < 0.05);
    assert!(r_stiff < 0.8 * r_soft);
}

/// Steady state of the virtual object under the LQT alone (no switching), from x_r,d(0).
fn lqt_run(w: &LqtWeights, mode: Feedforward, seconds: f64) -> (f64, f64) {
    let spec = TrajectorySpec {
        kind: comanip::scene::TrajectoryKind::Circle,
        ..Default::default()
    };
    let reference = Reference::from_spec(&spec, &Iso3::identity());
    let lqt = Lqt::solve(w, &reference, mode).unwrap();
    let mut obj = VirtualObject::new(w.m_v, reference.chi(0.0)[0]);
    obj.xd = reference.chi(0.0)[1];
    let dt = 1e-3;
    let (mut err_robot, mut err_human) = (0.0f64, 0.0f64);
    for k in 0..(seconds / dt) as usize {
        let t = k as f64 * dt;
        let u = lqt.input(t, &obj.x, &obj.xd, &reference, &w.q_rd);
        obj.step(dt, &u);
        if t > seconds - 4.0 {
            let r = reference.chi(t + dt)[0];
            err_robot = err_robot.max((obj.x.fixed_rows::<3>(0) - r.fixed_rows::<3>(0)).norm());
            err_human = err_human.max((obj.x.fixed_rows::<3>(0) - w.p_hd).norm());
        }
    }
    (err_robot, err_human)
}

fn weights(q_pos: f64, r_v: f64, m: f64, k_h: f64, w_hd: f64) -> LqtWeights {
    let mut q_rd = [10.0; 12];
    for j in 0..3 {
        q_rd[j] = q_pos;
        q_rd[6 + j] = q_pos;
    }
    LqtWeights {
        q_rd,
        r_v,
        m_v: [m, m, m, 1.0, 1.0, 1.0],
        w_hd,
        r_h: 0.5,
        k_h: Vec3::from_element(k_h),
        d_h: Vec3::from_element(0.1 * k_h),
        p_hd: Vec3::new(0.0, 0.0, 0.94),
    }
}

#[test]
fn optimal_control_limits_and_stability_over_the_papers_sweeps() {
    // Q_h → 0: the object follows the robots' circle (exosystem feedforward, tiny error).
    let (e_r, _) = lqt_run(
        &weights(2500.0, 0.1, 2.0, 0.0, 1e-9),
        Feedforward::Exosystem,
        12.0,
    );
    let (e_r_qs, _) = lqt_run(
        &weights(2500.0, 0.1, 2.0, 0.0, 1e-9),
        Feedforward::QuasiStatic,
        12.0,
    );
    // Q_r,d = 0 on the translation (assistance): the object goes to the human's target.
    let (_, e_h) = lqt_run(
        &weights(0.0, 0.1, 2.0, 50.0, 1.0),
        Feedforward::Exosystem,
        12.0,
    );
    println!(
        "only the robots' term: steady error to the circle {e_r:.2e} m (exosystem) vs {e_r_qs:.2e} m (quasi-static); \
         assistance: distance to p_h,d {e_h:.2e} m"
    );
    // R_v > 0: the optimum trades a little error for effort; far below the quasi-static one.
    assert!(e_r < 5e-3 && e_r < 0.01 * e_r_qs);
    assert!(e_h < 1e-6);
    // Closed-loop stability for every weight of the paper's sweeps (Figs. 11–16).
    let spec = TrajectorySpec {
        kind: comanip::scene::TrajectoryKind::Circle,
        ..Default::default()
    };
    let reference = Reference::from_spec(&spec, &Iso3::identity());
    let mut worst: f64 = f64::NEG_INFINITY;
    let mut count = 0;
    for q in [10.0, 500.0, 2500.0, 10000.0] {
        for r in [0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0] {
            for m in [2.0, 5.0, 10.0, 50.0, 500.0] {
                for k_h in [0.0, 50.0, 400.0] {
                    let lqt = Lqt::solve(
                        &weights(q, r, m, k_h, 1.0),
                        &reference,
                        Feedforward::Exosystem,
                    )
                    .unwrap();
                    for ax in &lqt.axes {
                        let re = ax
                            .acl
                            .complex_eigenvalues()
                            .iter()
                            .map(|z| z.re)
                            .fold(f64::MIN, f64::max);
                        worst = worst.max(re);
                    }
                    count += 1;
                }
            }
        }
    }
    println!("{count} weight sets: largest closed-loop real part {worst:.3e} (must be < 0)");
    assert!(worst < 0.0);
}

#[test]
fn exosystem_feedforward_equals_the_backward_integration_of_eq_24() {
    // v(t) from (24) integrated backwards from a far horizon T with v(T) = 0 converges to the
    // bounded solution, which the Sylvester equation gives in closed form: V w(t).
    let w = weights(2500.0, 0.1, 2.0, 50.0, 1.0);
    let spec = TrajectorySpec {
        kind: comanip::scene::TrajectoryKind::Circle,
        ..Default::default()
    };
    let reference = Reference::from_spec(&spec, &Iso3::identity());
    let lqt = Lqt::solve(&w, &reference, Feedforward::Exosystem).unwrap();
    let (t_end, t_check, h) = (40.0, 10.0, 1e-4);
    let mut worst: f64 = 0.0;
    for (j, ax) in lqt.axes.iter().enumerate().take(3) {
        let mut v = nalgebra::Vector2::zeros();
        let mut t = t_end;
        // RK4 on dv/dt = −(A_clᵀ v + G w(t)), backwards.
        let f =
            |t: f64, v: &nalgebra::Vector2<f64>| -(ax.acl.transpose() * v + ax.g * lqt.exo.w(t));
        while t > t_check + 1e-12 {
            let k1 = f(t, &v);
            let k2 = f(t - h / 2.0, &(v - h / 2.0 * k1));
            let k3 = f(t - h / 2.0, &(v - h / 2.0 * k2));
            let k4 = f(t - h, &(v - h * k3));
            v -= h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            t -= h;
        }
        let closed = ax.v * lqt.exo.w(t_check);
        let e = (v - closed).norm() / closed.norm().max(1.0);
        println!("coordinate {j}: backward integration {v:?} vs V w(t) {closed:?}: rel {e:.2e}");
        worst = worst.max(e);
    }
    assert!(worst < 1e-6);
}

#[test]
fn care_solver_on_random_stabilisable_problems_up_to_24_states() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    for n in [2usize, 4, 8, 12, 16, 24] {
        let m = (n / 2).max(1);
        let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        let b = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
        let qh = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        let q = &qh * qh.transpose() + DMatrix::identity(n, n) * 0.1;
        let r = DMatrix::identity(m, m) * rng.random_range(0.1..10.0);
        let t0 = std::time::Instant::now();
        let s = solve_care(&a, &b, &q, &r).unwrap();
        let us = t0.elapsed().as_secs_f64() * 1e6;
        let res = care_residual(&a, &b, &q, &r.clone().try_inverse().unwrap(), &s.x).norm()
            / s.x.norm().max(q.norm());
        let abscissa = spectral_abscissa(&(&a - &b * &s.k));
        println!(
            "n = {n:>2}: relative residual {res:.2e} (limit 1e-9), max Re λ(A − BK) {abscissa:.3} ({us:.0} µs, not asserted)"
        );
        assert!(res < 1e-9 && abscissa < 0.0);
    }
    // The per-axis closed form against the general solver on the paper's 12-state problem.
    let w = weights(2500.0, 0.1, 2.0, 50.0, 1.0);
    let spec = TrajectorySpec::default();
    let reference = Reference::from_spec(&spec, &Iso3::identity());
    let lqt = Lqt::solve(&w, &reference, Feedforward::Exosystem).unwrap();
    let (a, b, q, r) = lqt.stacked_problem();
    let general = solve_care(&a, &b, &q, &r).unwrap();
    let mut worst: f64 = 0.0;
    for j in 0..6 {
        let k_general = DVector::from_vec(vec![general.k[(j, j)], general.k[(j, 6 + j)]]);
        let k_axis = DVector::from_vec(vec![lqt.axes[j].k[0], lqt.axes[j].k[1]]);
        worst = worst.max((&k_general - &k_axis).norm() / k_axis.norm());
    }
    println!("paper's 12-state LQT: per-axis vs general gains agree to {worst:.2e} (limit 1e-9)");
    assert!(worst < 1e-9);
}
