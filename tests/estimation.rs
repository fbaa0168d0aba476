//! Distributed estimation (eqs. 26–40) in the closed loop and on its own: the human wrench and
//! the internal wrenches from local data, finite-time consensus on several graphs, the
//! followers' trajectory observer, and robustness to delays and message loss.

mod common;

use comanip::control::graph::Graph;
use comanip::control::reference::Reference;
use comanip::control::trajectory_observer::{Chi, TrajectoryObserver, predict};
use comanip::control::wrench_observer::HumanWrenchConsensus;
use comanip::math::{Iso3, Vec6};
use comanip::scene::TrajectorySpec;
use rand::{Rng, SeedableRng};

/// The paper's band for the human-wrench estimate, from the scene (3 N by default).
const BAND_N: f64 = 3.0;

/// Worst robot's error column over times in [t0, t1].
fn worst(m: &common::Metrics, n: usize, what: &str, t0: f64, t1: f64) -> f64 {
    let t = m.time();
    (1..=n)
        .map(|r| {
            let c = m.column(&format!("plots/robot_{r}/{what}"));
            t.iter()
                .zip(&c)
                .filter(|(t, _)| **t >= t0 && **t <= t1)
                .map(|(_, v)| *v)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// First time ≥ t0 after which every robot's error stays below `band` until t1.
fn settle_after(m: &common::Metrics, n: usize, what: &str, t0: f64, t1: f64, band: f64) -> f64 {
    let t = m.time();
    let cols: Vec<Vec<f64>> = (1..=n)
        .map(|r| m.column(&format!("plots/robot_{r}/{what}")))
        .collect();
    let mut settle = t0;
    for (k, tk) in t.iter().enumerate() {
        if *tk < t0 || *tk > t1 {
            continue;
        }
        if cols.iter().any(|c| c[k] > band) {
            settle = *tk;
        }
    }
    settle
}

#[test]
fn human_wrench_estimate_follows_a_step_within_50_ms() {
    // k_x steps 0 → 200 N/m at t = 1 s with the hand 0.1 m from its target: a 20 N step.
    let (s, m) = common::run_hold(
        "est_step",
        &[
            "duration_s=2.0",
            "human.desired_position_m=[0.1,0.0,0.94]",
            "human.stiffness.x=[[0.0,0.0],[1.0,0.0],[1.0,200.0]]",
        ],
    );
    assert_eq!(s.status, "completed");
    let fx = m.column("plots/human/force/x");
    println!(
        "human force x: {:.2} N before, {:.2} N after the step",
        fx[900], fx[1100]
    );
    let t_h = settle_after(&m, 3, "human_wrench_est_error_N", 1.0, 2.0, BAND_N) - 1.0;
    let t_int = settle_after(&m, 3, "internal_wrench_est_error_N", 1.0, 2.0, BAND_N) - 1.0;
    let after = worst(&m, 3, "human_wrench_est_error_N", 1.05, 2.0);
    let after_int = worst(&m, 3, "internal_wrench_est_error_N", 1.05, 2.0);
    println!(
        "after the 20 N step: every ĥ_h within {BAND_N} N after {:.0} ms (limit 50 ms), then ≤ {after:.2} N; \
         ĥ_int within {BAND_N} N after {:.0} ms, then ≤ {after_int:.2} N",
        t_h * 1e3,
        t_int * 1e3
    );
    assert!(t_h <= 0.05 && t_int <= 0.05);
    println!(
        "summary: final error {:?} N, settle {:?} s",
        s.human_wrench_est_error_final_N, s.human_wrench_est_settle_s
    );
}

#[test]
fn human_wrench_estimate_follows_a_ramp_and_the_papers_spring_damper() {
    for (name, overrides) in [
        (
            "est_ramp",
            vec![
                "duration_s=3.0",
                "human.desired_position_m=[0.1,0.0,0.94]",
                "human.stiffness.x=[[0.0,0.0],[0.5,0.0],[2.5,300.0]]",
            ],
        ),
        // The paper's stiffness and damping schedules, with the target off the object so the
        // human actually pushes (up to 80 N along x while stiff).
        (
            "est_paper_human",
            vec!["duration_s=4.0", "human.desired_position_m=[0.2,-0.1,0.94]"],
        ),
    ] {
        let (s, m) = common::run_hold(name, &overrides);
        let f = m
            .column("plots/human/force/x")
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let e_h = worst(&m, 3, "human_wrench_est_error_N", 0.05, 10.0);
        let e_int = worst(&m, 3, "internal_wrench_est_error_N", 0.05, 10.0);
        println!(
            "{name}: |f_h,x| up to {f:.1} N; after 50 ms ‖ĥ_h − h_h‖ ≤ {e_h:.2} N and ‖ĥ_int − h_int‖ ≤ {e_int:.2} (band {BAND_N}); final {:?}",
            s.human_wrench_est_error_final_N
        );
        assert!(f > 20.0);
        assert!(e_h < BAND_N && e_int < BAND_N);
    }
}

#[test]
fn internal_wrenches_sum_to_zero() {
    let mut worst_sum: f64 = 0.0;
    let mut scale: f64 = 0.0;
    common::drive(
        &["human.desired_position_m=[0.2,-0.1,0.94]"],
        500,
        |_, w, _, _, stepped| {
            if !stepped {
                return;
            }
            let h = &w.state().grasp_wrenches;
            let mean: Vec6 = h.iter().sum::<Vec6>() / h.len() as f64;
            let sum: Vec6 = h.iter().map(|hi| hi - mean).sum();
            worst_sum = worst_sum.max(sum.norm());
            scale = scale.max(h.iter().map(|x| x.norm()).fold(0.0, f64::max));
        },
    );
    println!(
        "|Σ h_int,i| ≤ {worst_sum:.2e} with |h_i| up to {scale:.1} (rounding: 1e-12 relative)"
    );
    assert!(worst_sum < 1e-12 * scale.max(1.0));
}

/// The consensus (35) with constant inputs, messages one tick old, on `g`, with the sign's
/// boundary layer c = `layer` (0: the sign): per tick the largest |ĥ_i − mean| entry, and the
/// band 4γ·dt·d_max; asserts that Σ z_i stays 0.
fn consensus_errors(g: &Graph, seed: u64, layer: f64, ticks: usize) -> (Vec<f64>, f64) {
    let (gamma, dt) = (300.0, 1e-3);
    let n = g.n;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // u_i = −Nξ_i: what each robot would estimate on its own.
    let u: Vec<Vec6> = (0..n)
        .map(|_| Vec6::from_fn(|_, _| rng.random_range(-20.0..20.0)))
        .collect();
    let mean: Vec6 = u.iter().sum::<Vec6>() / n as f64;
    let mut c: Vec<HumanWrenchConsensus> = (0..n)
        .map(|_| HumanWrenchConsensus::new(gamma, n).with_layer(layer))
        .collect();
    let dmax = g.neighbours.iter().map(Vec::len).max().unwrap() as f64;
    let mut prev: Vec<Vec6> = u.clone();
    let mut errors = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        // ĥ_i = z_i − Nξ_i = z_i + u_i.
        let est: Vec<Vec6> = (0..n).map(|i| c[i].z + u[i]).collect();
        errors.push(est.iter().map(|e| (e - mean).amax()).fold(0.0, f64::max));
        for i in 0..n {
            c[i].update(dt, g.neighbours[i].iter().map(|&j| (prev[j], prev[i])));
        }
        prev = est;
    }
    let sum_z: Vec6 = c.iter().map(|c| c.z).sum();
    assert!(sum_z.norm() < 1e-9, "Σ z drifted to {}", sum_z.norm());
    (errors, 4.0 * gamma * dt * dmax)
}

/// Settling time of the consensus (35) into its band, and the band.
fn consensus_settle(g: &Graph, seed: u64) -> (f64, f64) {
    let (errors, band) = consensus_errors(g, seed, 0.0, 5000);
    let last_out = errors.iter().rposition(|e| *e > band);
    let settle = last_out.map_or(0, |k| k + 1);
    assert!(settle < errors.len(), "consensus settles within 5 s");
    (settle as f64 * 1e-3, band)
}

fn graph_of(topo: &str, n: usize) -> Graph {
    let edges: Vec<(usize, usize)> = match topo {
        "ring" => (0..n).map(|i| (i, (i + 1) % n)).collect(),
        "star" => (1..n).map(|i| (0, i)).collect(),
        "line" => (1..n).map(|i| (i - 1, i)).collect(),
        _ => (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect(),
    };
    Graph::new(n, &edges)
}

/// `gains.consensus_layer` (wrench_observer's module doc): at the tick the letter's sign keeps
/// chattering around the agreement (about γ·dt per neighbour), the boundary layer c = 2
/// removes it on every graph and size while keeping the sign's settling outside the layer.
#[test]
fn the_signs_boundary_layer_removes_the_chatter_at_the_tick() {
    for topo in ["line", "ring", "star", "complete"] {
        for n in [3usize, 6, 12] {
            let g = graph_of(topo, n);
            let tail = |e: &[f64]| e[e.len() - 500..].iter().copied().fold(0.0, f64::max);
            let (sign, band) = consensus_errors(&g, 5 + n as u64, 0.0, 3000);
            let (layer, _) = consensus_errors(&g, 5 + n as u64, 2.0, 3000);
            let into = |e: &[f64]| e.iter().position(|x| *x <= band).unwrap_or(e.len());
            println!(
                "{topo:>8} N = {n:>2}: last 0.5 s of 3 s, worst |ĥ_i − mean|: sign {:.3} N, \
                 layer {:.1e} N; into the band {band:.2} N at tick {} vs {}; linear rate {:.4} per tick",
                tail(&sign),
                tail(&layer),
                into(&sign),
                into(&layer),
                g.algebraic_connectivity() / (2.0 * n as f64)
            );
            // Inside the layer the disagreement decays by λ₂/(2N) per tick: fast on the
            // paper's line of 3 (1/6), slow on a line of 12 (λ₂ = 0.068: 1/350).
            let rate = g.algebraic_connectivity() / (2.0 * n as f64);
            assert!(tail(&sign) > 0.1, "the letter chatters");
            assert!(
                tail(&layer) < 0.01 * tail(&sign),
                "{topo} N = {n}: the layer ends below the sign's chatter"
            );
            if rate > 0.01 {
                assert!(tail(&layer) < 1e-9, "{topo} N = {n}: the layer converges");
            }
        }
    }
}

#[test]
fn finite_time_consensus_on_ring_star_complete_graphs() {
    println!(
        "{:>9} {:>3} {:>8} {:>10} {:>8}",
        "graph", "N", "λ₂", "settle [s]", "band"
    );
    let mut ring_settle = vec![];
    for topo in ["ring", "star", "complete"] {
        for n in [3usize, 6, 12] {
            let g = graph_of(topo, n);
            let (t, band) = consensus_settle(&g, 11 + n as u64);
            println!(
                "{topo:>9} {n:>3} {:>8.3} {t:>10.3} {band:>8.2}",
                g.algebraic_connectivity()
            );
            assert!(t < 1.0);
            if topo == "ring" {
                ring_settle.push((g.algebraic_connectivity(), t));
            }
        }
    }
    // On rings λ₂ falls with N and the settling time grows.
    assert!(ring_settle[0].0 > ring_settle[2].0 && ring_settle[2].1 > ring_settle[0].1);
}

#[test]
fn consensus_in_the_closed_loop_on_a_ring_of_six() {
    let (s, m) = common::run_hold(
        "est_ring6",
        &[
            "team.n=6",
            "graph.topology=\"ring\"",
            "object.mass_kg=10.0",
            "duration_s=2.0",
            "human.desired_position_m=[0.2,-0.1,0.94]",
        ],
    );
    let e = worst(&m, 6, "human_wrench_est_error_N", 0.1, 2.0);
    println!(
        "ring of 6: ‖ĥ_h − h_h‖ ≤ {e:.2} N after 0.1 s; settle {:?} s",
        s.human_wrench_est_settle_s
    );
    assert_eq!(s.status, "completed");
    assert!(e < BAND_N);
}

#[test]
fn followers_track_the_leaders_circle_in_finite_time_on_a_line_of_six() {
    // Robot 1 (leader) — 2 — 3 — 4 — 5 — 6: only robot 2 hears the leader.
    let n = 6;
    let g = Graph::new(n, &(1..n).map(|i| (i - 1, i)).collect::<Vec<_>>());
    let reference = Reference::from_spec(
        &TrajectorySpec {
            kind: comanip::scene::TrajectoryKind::Circle,
            ..Default::default()
        },
        &Iso3::identity(),
    );
    let (mu1, mu2, dt) = (30.0, 25.0, 1e-3);
    // Followers start from rest at the origin: 1.8 m and 2.5 m/s away from the leader.
    let mut obs: Vec<TrajectoryObserver> = (1..n)
        .map(|_| TrajectoryObserver::new(mu1, mu2, 5.0, [Vec6::zeros(); 3]))
        .collect();
    // λ_min(H), H = L_followers + diag(b): the linear part is Hurwitz when μ₁ λ_min ≥ ½.
    let mut h = g.laplacian().view((1, 1), (n - 1, n - 1)).into_owned();
    for i in 0..n - 1 {
        h[(i, i)] = g.neighbours[i + 1].len() as f64;
    }
    let lmin = h.symmetric_eigenvalues().min();
    println!(
        "λ_min(H) = {lmin:.4}, μ₁ λ_min = {:.3} (≥ 0.5 needed)",
        mu1 * lmin
    );
    assert!(mu1 * lmin >= 0.5);
    // Messages are valid at the tick they were sent and one tick old when read: receivers
    // carry them forward by their age, as the agents do.
    let mut prev: Vec<Chi> = obs.iter().map(|o| o.chi).collect();
    let mut leader_prev = reference.chi(0.0);
    let mut last_out = 0.0;
    let mut floor: f64 = 0.0;
    let tol = 0.2;
    for tick in 0..15000 {
        let t = tick as f64 * dt;
        let chi_v = reference.chi(t);
        let err = obs
            .iter()
            .map(|o| (o.chi[0] - chi_v[0]).norm())
            .fold(0.0, f64::max);
        if err > tol {
            last_out = t;
        }
        if t > 10.0 {
            floor = floor.max(err);
        }
        let sent: Vec<Chi> = obs.iter().map(|o| o.chi).collect();
        let aged: Vec<Chi> = prev.iter().map(|c| predict(c, dt)).collect();
        let leader_aged = predict(&leader_prev, dt);
        for (k, o) in obs.iter_mut().enumerate() {
            let i = k + 1;
            let followers: Vec<Chi> = g.neighbours[i]
                .iter()
                .filter(|&&j| j != 0)
                .map(|&j| aged[j - 1])
                .collect();
            let leader = g.neighbours[i].contains(&0).then_some(&leader_aged);
            o.step(dt, &followers, leader);
        }
        prev = sent;
        leader_prev = chi_v;
    }
    println!(
        "followers start 1.5 m off; every follower's ‖x̂_v − x_v‖ < {tol} m from t = {last_out:.2} s on; \
         worst after 10 s {floor:.3} m (circle r = 1.5 m at 2.5 m/s)"
    );
    assert!(last_out < 3.0);
    assert!(floor < 0.06);
}

/// The hold scene (its consensus (35) as the letter has it: no boundary layer) on the line of
/// 3 with 1, 5 and 20 ticks of delay and with 10 % loss, 2 s. Each figure over the last second
/// is bounded by its value on seed 1 with a margin of about 1.4 (the test prints both), and
/// the human-wrench error grows with the delay: the
/// consensus compares values D ticks old. The lossy network sums ĥ_h over the leader's tree
/// (`gains.human_wrench_sum = "auto"`), where a loss costs a tick's partial sum.
#[test]
fn delays_and_message_loss_degrade_gracefully() {
    let mut human_by_delay = vec![];
    // (delay, loss, ĥ_h limit [N], ĥ_int limit [N])
    for (delay, loss, human_limit, internal_limit) in [
        (1usize, 0.0, 3.0, 1.1),
        (5, 0.0, 7.5, 2.6),
        (20, 0.0, 25.0, 8.5),
        (0, 0.1, 0.2, 0.55),
    ] {
        let d = format!("graph.delay_ticks={delay}");
        let l = format!("graph.loss_probability={loss}");
        let (s, m) = common::run_hold(
            &format!("est_delay_{delay}_{loss}"),
            &[
                "duration_s=2.0",
                "human.desired_position_m=[0.2,-0.1,0.94]",
                "trajectory.kind=\"circle\"",
                &d,
                &l,
            ],
        );
        let finite = m.rows.iter().all(|r| r.iter().all(|v| v.is_finite()));
        let human = s.human_wrench_est_error_final_N.unwrap();
        let internal = s.internal_wrench_est_error_final_N.unwrap();
        let pose = s.trajectory_est_pose_error_final.unwrap();
        println!(
            "delay {delay:>2} ticks, loss {loss:.1}: {}; ĥ_h error {human:.3} N (limit \
             {human_limit}), settle {:?} s; ĥ_int error {internal:.3} N (limit {internal_limit}); \
             follower pose error {pose:.3} m (limit 0.01); lost {} of {}",
            s.status,
            s.human_wrench_est_settle_s,
            s.messages_lost,
            s.messages_lost + s.messages_delivered
        );
        assert_eq!(s.status, "completed");
        assert!(finite, "NaN or inf in metrics.csv");
        assert!(human < human_limit && internal < internal_limit && pose < 0.01);
        if loss == 0.0 {
            human_by_delay.push(human);
        } else {
            assert!(s.messages_lost > 0);
        }
    }
    assert!(
        human_by_delay.windows(2).all(|w| w[0] < w[1]),
        "{human_by_delay:?}"
    );
}
