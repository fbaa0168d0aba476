//! The robot's own model against independent checks: finite differences of the forward
//! kinematics (Jacobian, J̇q̇, Ṁ, Christoffel symbols), RNEA vs M q̈ + C q̇ + g, the
//! skew-symmetry of Ṁ − 2C, the kinetic energy, and rapier's own multibody for the same
//! configuration (link poses, body Jacobians, mass matrix).

mod common;

use comanip::math::{Vec3, Vec6, orientation_error, stack};
use comanip::model::dynamics::{crba, gravity, kinetic_energy, mass_matrix_dot_and_coriolis, rnea};
use comanip::model::kinematics::{Kinematics, body_poses};
use comanip::team::TeamModel;
use comanip::world::{Engine, RapierEngine};
use nalgebra::{DMatrix, DVector};

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1e-300)
}

#[test]
fn urdf_has_the_smart_six_layout() {
    let m = common::model();
    let names: Vec<&str> = m.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        ["base_x", "base_y", "j1", "j2", "j3", "j4", "j5", "j6"]
    );
    let arm: f64 = m.bodies[2..].iter().map(|b| b.mass).sum::<f64>() + 40.0; // + fixed arm base
    println!(
        "arm mass {arm} kg (catalogue ≈ 160 kg), robot moving mass {} kg",
        m.total_mass()
    );
    assert!((arm - 160.0).abs() < 10.0);
    assert!(m.frame_id("grasp").is_some());
    // The zero configuration with J3 = −90° puts the wrist centre at the catalogue's reach:
    // x = a1 + d4 = 0.797 m, z = 0.30 (mount) + d1 + a2 + a3 = 1.47 m.
    let mut q = vec![0.0; 8];
    q[4] = -std::f64::consts::FRAC_PI_2;
    let x = body_poses(&m, &comanip::math::Iso3::identity(), &q);
    let wrist = x[6].translation.vector; // j5 body origin
    println!("wrist centre at J3 = -90°: {wrist:?}");
    assert!((wrist - Vec3::new(0.797, 0.0, 1.47)).norm() < 1e-12);
}

#[test]
fn jacobian_matches_finite_differences_of_the_forward_kinematics() {
    let m = common::model();
    let x_wr = common::placement();
    let grasp = m.frame_id("grasp").unwrap();
    let h = 1e-6;
    for seed in SEEDS {
        let (q, _, _) = common::random_state(&m, seed);
        let k = Kinematics::at_rest(&m, &x_wr, &q);
        let x = k.frame_pose(&m, grasp);
        let jac = k.point_jacobian(&m, m.frames[grasp].body, &x.translation.vector);
        let mut fd = DMatrix::zeros(6, m.ndof());
        for i in 0..m.ndof() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[i] += h;
            qm[i] -= h;
            let xp = Kinematics::at_rest(&m, &x_wr, &qp).frame_pose(&m, grasp);
            let xm = Kinematics::at_rest(&m, &x_wr, &qm).frame_pose(&m, grasp);
            let dp = (xp.translation.vector - xm.translation.vector) / (2.0 * h);
            let dw = orientation_error(&xp.rotation, &xm.rotation) / (2.0 * h);
            fd.set_column(i, &stack(&dp, &dw));
        }
        let e = rel(&jac, &fd);
        println!("seed {seed}: |J − J_fd|/|J| = {e:.2e} (tolerance 1e-8)");
        assert!(e < 1e-8);
    }
}

#[test]
fn jdot_qd_matches_finite_differences_along_the_motion() {
    let m = common::model();
    let x_wr = common::placement();
    let grasp = m.frame_id("grasp").unwrap();
    let body = m.frames[grasp].body;
    let h = 1e-6;
    for seed in SEEDS {
        let (q, qd, _) = common::random_state(&m, seed);
        let jq = |q: &[f64]| {
            let k = Kinematics::at_rest(&m, &x_wr, q);
            let p = k.frame_pose(&m, grasp).translation.vector;
            k.point_jacobian(&m, body, &p) * DVector::from_column_slice(&qd)
        };
        let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
        let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
        let fd = (jq(&qp) - jq(&qm)) / (2.0 * h);
        let k = Kinematics::new(&m, &x_wr, &q, &qd, &vec![0.0; m.ndof()]);
        let p = k.frame_pose(&m, grasp).translation.vector;
        let a = k.point_acceleration(body, &p);
        let e = (a - Vec6::from_column_slice(fd.as_slice())).amax() / fd.amax();
        println!("seed {seed}: |J̇q̇ − fd|/|fd| = {e:.2e} (tolerance 1e-7)");
        assert!(e < 1e-7);
    }
}

#[test]
fn rnea_equals_mass_matrix_coriolis_and_gravity() {
    let m = common::model();
    let x_wr = common::placement();
    for seed in SEEDS {
        let (q, qd, qdd) = common::random_state(&m, seed);
        let tau = rnea(&m, &x_wr, &q, &qd, &qdd);
        let mm = crba(&m, &x_wr, &q);
        let (_, c) = mass_matrix_dot_and_coriolis(&m, &x_wr, &q, &qd);
        let g = gravity(&m, &x_wr, &q);
        let rhs =
            &mm * DVector::from_column_slice(&qdd) + &c * DVector::from_column_slice(&qd) + &g;
        let e = (&tau - &rhs).amax() / tau.amax();
        println!("seed {seed}: |RNEA − (Mq̈ + Cq̇ + g)|/|τ| = {e:.2e} (tolerance 1e-12)");
        assert!(e < 1e-12);
    }
}

#[test]
fn mass_matrix_gives_the_kinetic_energy_and_is_positive_definite() {
    let m = common::model();
    let x_wr = common::placement();
    for seed in SEEDS {
        let (q, qd, _) = common::random_state(&m, seed);
        let mm = crba(&m, &x_wr, &q);
        let v = DVector::from_column_slice(&qd);
        let t_m = 0.5 * v.dot(&(&mm * &v));
        let t_b = kinetic_energy(&m, &x_wr, &q, &qd);
        println!("seed {seed}: ½q̇ᵀMq̇ = {t_m:.12} J, Σ body energies = {t_b:.12} J");
        assert!((t_m - t_b).abs() < 1e-10 * t_b);
        assert!((&mm - mm.transpose()).amax() < 1e-12 * mm.amax());
        assert!(mm.clone().cholesky().is_some());
    }
}

#[test]
fn mass_matrix_derivative_and_christoffel_coriolis_match_finite_differences() {
    let m = common::model();
    let x_wr = common::placement();
    let n = m.ndof();
    let h = 1e-6;
    for seed in SEEDS {
        let (q, qd, _) = common::random_state(&m, seed);
        let (mdot, c) = mass_matrix_dot_and_coriolis(&m, &x_wr, &q, &qd);
        // ∂M/∂q_k by central differences.
        let dm: Vec<DMatrix<f64>> = (0..n)
            .map(|k| {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[k] += h;
                qm[k] -= h;
                (crba(&m, &x_wr, &qp) - crba(&m, &x_wr, &qm)) / (2.0 * h)
            })
            .collect();
        let mdot_fd = dm
            .iter()
            .zip(&qd)
            .fold(DMatrix::zeros(n, n), |acc, (d, v)| acc + d * *v);
        // C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k.
        let c_fd = DMatrix::from_fn(n, n, |i, j| {
            (0..n)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
                .sum()
        });
        let e_mdot = rel(&mdot, &mdot_fd);
        let e_c = rel(&c, &c_fd);
        let skew = &mdot - 2.0 * &c;
        let e_skew = (&skew + skew.transpose()).amax() / mdot.amax();
        println!(
            "seed {seed}: Ṁ vs fd {e_mdot:.2e}, C vs Christoffel fd {e_c:.2e}, |(Ṁ−2C) + (Ṁ−2C)ᵀ| {e_skew:.2e}"
        );
        assert!(e_mdot < 1e-7 && e_c < 1e-7 && e_skew < 1e-12);
    }
}

/// The rapier engine of a scene at its initial state, and its team.
fn rapier_engine(scene: &comanip::scene::Scene) -> (TeamModel, RapierEngine) {
    let (team, initial) = comanip::setup::team(scene).expect("scene builds");
    let engine = RapierEngine::new(&team, &initial, comanip::setup::solver(scene));
    (team, engine)
}

/// Rapier's multibody at the same configuration: link poses, body Jacobians and mass matrix.
#[test]
fn model_agrees_with_rapier_multibody() {
    let scene = common::hold_scene(&[]);
    let (team, mut world) = rapier_engine(&scene);
    let m = team.model(0).clone();
    let n = m.ndof();
    for (i, x_wr) in team.placements.iter().enumerate() {
        for seed in SEEDS {
            let (q, qd, _) = common::random_state(&m, seed + 10 * i as u64);
            world.set_joint_state(i, &q, &qd);
            let (q_r, qd_r) = world.joint_state(i);
            assert!(
                (q_r - DVector::from_column_slice(&q)).amax() < 1e-12,
                "joint state round trip"
            );
            assert!((qd_r - DVector::from_column_slice(&qd)).amax() < 1e-12);
            let k = Kinematics::at_rest(&m, x_wr, &q);
            // Link poses.
            let mut e_pose: f64 = 0.0;
            for (b, x) in world.link_poses(i).iter().enumerate() {
                e_pose = e_pose.max((x.translation.vector - k.x_wb[b].translation.vector).norm());
                e_pose = e_pose.max(x.rotation.angle_to(&k.x_wb[b].rotation));
            }
            // Body Jacobians: rapier maps its generalized velocity to [v_com; ω] of each link.
            let dof = world.robots[i].dof.clone();
            let links = world.robots[i].links.clone();
            let link_ids = world.robots[i].link_ids.clone();
            let mut e_jac: f64 = 0.0;
            for b in 0..n {
                let (_, com) = world.body_mass_and_com(links[b]);
                let mine = k.point_jacobian(&m, Some(b), &com);
                let theirs = world.multibody(i).body_jacobian(link_ids[b]);
                let theirs = DMatrix::from_fn(6, n, |r, c| theirs[(r, dof[c])]);
                e_jac = e_jac.max((&mine - &theirs).amax());
            }
            // Mass matrix from rapier's factorisation (dt = 0: no damping term).
            let (mb, bodies) = world.multibody_mut_and_bodies(i);
            mb.dof_inverse_inertia(bodies);
            let lu = mb.inv_augmented_mass();
            let mut minv = DMatrix::zeros(n, n);
            for c in 0..n {
                let mut e = DVector::zeros(n);
                e[c] = 1.0;
                lu.solve_mut(&mut e);
                minv.set_column(c, &e);
            }
            let m_rapier = minv.try_inverse().expect("invertible");
            let m_rapier = DMatrix::from_fn(n, n, |r, c| m_rapier[(dof[r], dof[c])]);
            let m_mine = crba(&m, x_wr, &q);
            let e_m = rel(&m_mine, &m_rapier);
            println!(
                "robot {} seed {seed}: link pose {e_pose:.2e} m/rad, body Jacobian {e_jac:.2e}, mass matrix rel {e_m:.2e} (tolerance 1e-9)",
                i + 1
            );
            assert!(e_pose < 1e-9 && e_jac < 1e-9 && e_m < 1e-9);
        }
    }
}

/// The vendored rapier skips a step's first forward kinematics while the multibody's link poses
/// are still those of its coordinates (patches/README.md). Three worlds stepped alike, one of
/// them told its own joint state again before the last step (which makes rapier run that
/// forward kinematics), one its whole state through `World::set_state` (poses only, the
/// Jacobians left stale): the steps must agree bit for bit, and the flag must follow.
#[test]
fn skipping_the_steps_first_forward_kinematics_changes_nothing() {
    let scene = common::hold_scene(&[]);
    let (team, mut a) = rapier_engine(&scene);
    let (_, mut b) = rapier_engine(&scene);
    // `c` is told its state by `RapierEngine::set_state`, which updates rapier's link poses
    // but not its body Jacobians and marks them stale.
    let (_, mut c) = rapier_engine(&scene);
    let n = team.model(0).ndof();
    let robots = team.robots();
    let step = |w: &mut RapierEngine, k: usize| {
        // Arbitrary torques that move every joint: a state far from rest.
        let torques: Vec<DVector<f64>> = (0..robots)
            .map(|i| DVector::from_fn(n, |j, _| 40.0 * ((k + 3 * i + j) as f64).sin()))
            .collect();
        let mut chain = w.state();
        let p_h = chain.x_wo.translation.vector;
        w.step(
            &team,
            &mut chain,
            &torques,
            &Vec3::zeros(),
            &p_h,
            &mut vec![],
        );
    };
    for k in 0..20 {
        step(&mut a, k);
        step(&mut b, k);
        step(&mut c, k);
    }
    let state = c.state();
    c.set_state(&state);
    assert!((0..robots).all(|i| !c.multibody(i).kinematics_current()));
    let poses_equal = (0..robots).all(|i| a.link_poses(i) == c.link_poses(i));
    assert!(
        poses_equal,
        "set_state's poses-only kinematics gives the same link poses"
    );
    assert!((0..robots).all(|i| a.multibody(i).kinematics_current()));
    for i in 0..robots {
        let (q, qd) = b.joint_state(i);
        b.set_joint_state(i, q.as_slice(), qd.as_slice());
        assert!(
            !b.multibody(i).kinematics_current(),
            "a mutable access marks it stale"
        );
    }
    step(&mut a, 20);
    step(&mut b, 20);
    step(&mut c, 20);
    let mut worst: f64 = 0.0;
    for other in [&b, &c] {
        for i in 0..robots {
            let ((qa, qda), (qb, qdb)) = (a.joint_state(i), other.joint_state(i));
            worst = worst.max((qa - qb).amax()).max((qda - qdb).amax());
            assert!(other.multibody(i).kinematics_current());
        }
        let (va, vb) = (a.object_velocity(), other.object_velocity());
        worst = worst.max((va.0 - vb.0).amax()).max((va.1 - vb.1).amax());
    }
    println!(
        "skipped vs run forward kinematics, one step: largest difference {worst:e} (expected 0)"
    );
    assert_eq!(worst, 0.0);
}

/// The vendored rapier factors its mass matrices with its own `MassLu` (patches/README.md),
/// written to do nalgebra's `LU` arithmetic in the same order: the packed factors, the row
/// swaps and the solutions must be nalgebra's to the bit, for matrices that pivot, for the
/// sizes it specialises (6, 8) and others, for a leading block of a larger matrix, and for a
/// column with no pivot (nalgebra skips it, and its solve reports the zero diagonal).
#[test]
fn rapiers_mass_lu_is_nalgebras_lu_to_the_bit() {
    use rapier3d_f64::dynamics::MassLu;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut lu = MassLu::default();
    let mut swapped = 0;
    for (case, n) in [1usize, 2, 3, 6, 8, 8, 9, 14, 20].into_iter().enumerate() {
        let mut m = DMatrix::from_fn(n + 2, n + 1, |_, _| next());
        let singular = case == 5;
        if singular {
            for r in 0..n {
                m[(r, 2)] = 0.0;
            }
        }
        let block = m.view((0, 0), (n, n)).into_owned();
        let theirs = nalgebra::LU::new(block.clone());
        lu.factor(&m, n);
        swapped += lu.swaps().len();
        let (l, u) = (theirs.l(), theirs.u());
        let mut packed = u.clone();
        for c in 0..n {
            for r in c + 1..n {
                packed[(r, c)] = l[(r, c)];
            }
        }
        let same = |a: &DMatrix<f64>, b: &DMatrix<f64>| {
            a.shape() == b.shape()
                && a.iter()
                    .zip(b.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        assert!(same(&packed, lu.packed()), "factors differ, n = {n}");
        let b = DMatrix::from_fn(n, 3, |_, _| next());
        let (mut x_theirs, mut x_mine) = (b.clone(), b.clone());
        let (ok_theirs, ok_mine) = (theirs.solve_mut(&mut x_theirs), lu.solve_mut(&mut x_mine));
        assert_eq!(ok_theirs, ok_mine, "n = {n}");
        assert_eq!(ok_mine, !singular, "n = {n}");
        assert!(same(&x_theirs, &x_mine), "solutions differ, n = {n}");
        // A view of a longer vector, as rapier solves into its Jacobian buffer.
        let mut v = DVector::from_fn(n + 4, |_, _| next());
        let mut v_theirs = v.rows(2, n).into_owned();
        theirs.solve_mut(&mut v_theirs);
        lu.solve_mut(&mut v.rows_mut(2, n));
        assert!(
            v.rows(2, n)
                .iter()
                .zip(v_theirs.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "vector solve differs, n = {n}"
        );
    }
    println!("MassLu vs nalgebra's LU: 9 matrices, {swapped} row swaps, all bit-identical");
    assert!(swapped > 10, "the cases pivot");
}

/// The Slotine-Li regressor: Y π = M q̈_r + C(q, q̇) q̇_r + g + F q̇_r with the Christoffel C,
/// against CRBA, the analytic C and RNEA's gravity; and the O(n) pass against the same.
#[test]
fn slotine_li_regressor_matches_the_model() {
    use comanip::model::regressor::{
        parameters, regressor, regressor_products, slotine_li_torques,
    };
    use rand::{Rng, SeedableRng};
    let m = common::model();
    let x_wr = common::placement();
    let friction = 0.7;
    let pi = parameters(&m, friction);
    assert_eq!(pi.len(), 11 * m.ndof());
    for seed in SEEDS {
        let (q, qd, qdd_r) = common::random_state(&m, seed);
        let (_, qd_r, _) = common::random_state(&m, seed + 100);
        let mm = crba(&m, &x_wr, &q);
        let (_, c) = mass_matrix_dot_and_coriolis(&m, &x_wr, &q, &qd);
        let g = gravity(&m, &x_wr, &q);
        let qdr = DVector::from_column_slice(&qd_r);
        let want = &mm * DVector::from_column_slice(&qdd_r) + &c * &qdr + &g + &qdr * friction;
        let y = regressor(&m, &x_wr, &q, &qd, &qd_r, &qdd_r);
        let got = &y * &pi;
        let e = (&got - &want).amax() / want.amax();
        let fast = slotine_li_torques(&m, &x_wr, &q, &qd, &qd_r, &qdd_r) + &qdr * friction;
        let e_fast = (&fast - &want).amax() / want.amax();
        println!(
            "seed {seed}: |Yπ − (Mq̈_r + Cq̇_r + g + Fq̇_r)|/|τ| = {e:.2e}; O(n) pass {e_fast:.2e} (tolerance 1e-9)"
        );
        assert!(e < 1e-9 && e_fast < 1e-9);
        // The products the adaptive law uses, without forming Y, against the full matrix.
        let (_, w, _) = common::random_state(&m, seed + 200);
        let w = DVector::from_column_slice(&w);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let pi_r = pi.map(|p| p * rng.random_range(0.5..1.5));
        let (y_pi, yt_w) = regressor_products(&m, &x_wr, &q, &qd, &qd_r, &qdd_r, &pi_r, &w);
        let e_pi = (&y_pi - &y * &pi_r).amax() / (&y * &pi_r).amax();
        let e_w = (&yt_w - y.transpose() * &w).amax() / (y.transpose() * &w).amax();
        println!(
            "  products: |Yπ − (Y)π| {e_pi:.2e}, |Yᵀw − (Y)ᵀw| {e_w:.2e} (relative, tolerance 1e-12)"
        );
        assert!(e_pi < 1e-12 && e_w < 1e-12);
        // Independently of Y's code: for any robot m, π_m·(Yᵀw) = w·(M_m q̈_r + C_m q̇_r + g_m),
        // the right side from CRBA and the Christoffel C of m itself (here ±30 % variants).
        for k in 0..3 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed * 10 + k);
            let other = comanip::control::adaptive::perturbed_model(&m, 0.3, &mut rng);
            let pi_o = parameters(&other, 0.0);
            let (_, c_o) = mass_matrix_dot_and_coriolis(&other, &x_wr, &q, &qd);
            let tau_o = crba(&other, &x_wr, &q) * DVector::from_column_slice(&qdd_r)
                + &c_o * &qdr
                + gravity(&other, &x_wr, &q);
            let (lhs, rhs) = (pi_o.dot(&yt_w), w.dot(&tau_o));
            let e = (lhs - rhs).abs() / (w.norm() * tau_o.norm());
            if k == 0 {
                println!(
                    "  π_m·(Yᵀw) vs w·τ_m (CRBA, C, g of a ±30 % robot): {e:.2e} (tolerance 1e-12)"
                );
            }
            assert!(e < 1e-12, "π·(Yᵀw) = {lhs} vs w·τ = {rhs}: {e:.2e}");
        }
    }
}

/// The adaptive law's initial estimate (`perturbed_model`) stays a physical robot: every mass
/// within ±e, every link's inertia about its COM (rebuilt from the ten joint-frame parameters
/// the law adapts) positive definite, M̂(q) positive definite, for the paper's 5 % and for
/// 30 %. Perturbing the ten parameters themselves instead gives indefinite COM inertias
/// (counted, printed). And K_π⁻¹'s diagonal is k times each parameter's squared scale.
#[test]
fn perturbed_model_stays_physical_and_adaptation_gains_scale() {
    use comanip::control::adaptive::{adaptation_gains, perturbed_model};
    use comanip::model::regressor::{PARAMS_PER_BODY, parameters};
    use rand::{Rng, SeedableRng};
    let m = common::model();
    let x_wr = common::placement();
    // I_c from [m, mc, I_O] (Pinocchio's order) by the parallel-axis theorem.
    let com_inertia = |p: &[f64]| {
        let c = Vec3::new(p[1], p[2], p[3]) / p[0];
        let i_o = nalgebra::Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
        i_o - p[0] * (c.norm_squared() * nalgebra::Matrix3::identity() - c * c.transpose())
    };
    let min_eig = |i: nalgebra::Matrix3<f64>| i.symmetric_eigenvalues().min();
    let truth = parameters(&m, 0.0);
    for e in [0.05, 0.3] {
        let mut naive_indefinite = 0;
        let mut worst = f64::INFINITY;
        for seed in 0..20u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let est = perturbed_model(&m, e, &mut rng);
            let pi = parameters(&est, 0.0);
            for (b, (body, orig)) in est.bodies.iter().zip(&m.bodies).enumerate() {
                assert!((body.mass / orig.mass - 1.0).abs() <= e + 1e-12);
                let p = &pi.as_slice()[PARAMS_PER_BODY * b..PARAMS_PER_BODY * (b + 1)];
                let lam = min_eig(com_inertia(p)) / orig.inertia.trace();
                worst = worst.min(lam);
                assert!(lam > 0.0, "link {b}: COM inertia not positive definite");
                let naive: Vec<f64> = truth.as_slice()
                    [PARAMS_PER_BODY * b..PARAMS_PER_BODY * (b + 1)]
                    .iter()
                    .map(|v| v * (1.0 + rng.random_range(-e..e)))
                    .collect();
                if min_eig(com_inertia(&naive)) <= 0.0 {
                    naive_indefinite += 1;
                }
            }
            let (q, _, _) = common::random_state(&m, seed);
            assert!(crba(&est, &x_wr, &q).cholesky().is_some(), "M̂(q) not PD");
        }
        println!(
            "±{:.0} %: smallest COM-inertia eigenvalue / trace {worst:.3e} (> 0); the naive \
             per-parameter perturbation: {naive_indefinite} of {} links indefinite",
            e * 100.0,
            20 * m.bodies.len()
        );
    }
    let k = 1e-3;
    let gain = adaptation_gains(&m, k);
    for (b, body) in m.bodies.iter().enumerate() {
        let l = body
            .com
            .norm()
            .max((body.inertia.trace() / body.mass).sqrt())
            .max(0.05);
        let g = &gain.as_slice()[PARAMS_PER_BODY * b..PARAMS_PER_BODY * (b + 1)];
        assert!((g[0] / (k * body.mass.powi(2)) - 1.0).abs() < 1e-12);
        assert!((g[1] / (k * (body.mass * l).powi(2)) - 1.0).abs() < 1e-12);
        assert!((g[9] / (k * (body.mass * l * l).powi(2)) - 1.0).abs() < 1e-12);
    }
    assert!(
        gain.rows(PARAMS_PER_BODY * m.ndof(), m.ndof())
            .iter()
            .all(|&g| g == k)
    );
}

/// The adaptive law's null-space damping goes through Khatib's dynamically consistent
/// projection: the projected torque accelerates the grasp frame by nothing (checked with the
/// mass matrix rebuilt column by column from RNEA, not the CRBA the projection uses), it
/// removes any task wrench Jᵀw, and projecting twice changes nothing.
#[test]
fn null_space_torque_leaves_the_task_unaccelerated() {
    use comanip::control::adaptive::dynamically_consistent_null_torque;
    use rand::{Rng, SeedableRng};
    let m = common::model();
    let x_wr = common::placement();
    let grasp = m.frame_id("grasp").unwrap();
    let n = m.ndof();
    let mut worst = [0.0f64; 3];
    for seed in SEEDS {
        let (q, _, _) = common::random_state(&m, seed);
        let k = Kinematics::at_rest(&m, &x_wr, &q);
        let x = k.frame_pose(&m, grasp);
        let jac = k.point_jacobian(&m, m.frames[grasp].body, &x.translation.vector);
        let mass = crba(&m, &x_wr, &q);
        let g = gravity(&m, &x_wr, &q);
        let zeros = vec![0.0; n];
        let mass_rnea = DMatrix::from_fn(n, n, |r, c| {
            let mut e = zeros.clone();
            e[c] = 1.0;
            rnea(&m, &x_wr, &q, &zeros, &e)[r] - g[r]
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let tau0 = DVector::from_fn(n, |_, _| rng.random_range(-100.0..100.0));
        let w = DVector::from_fn(6, |_, _| rng.random_range(-50.0..50.0));
        let tau = dynamically_consistent_null_torque(&mass, &jac, &tau0).unwrap();
        let acc = |t: &DVector<f64>| &jac * mass_rnea.clone().lu().solve(t).unwrap();
        let task =
            dynamically_consistent_null_torque(&mass, &jac, &(jac.transpose() * &w)).unwrap();
        let twice = dynamically_consistent_null_torque(&mass, &jac, &tau).unwrap();
        worst[0] = worst[0].max(acc(&tau).norm() / acc(&tau0).norm());
        worst[1] = worst[1].max(task.norm() / (jac.transpose() * &w).norm());
        worst[2] = worst[2].max((twice - &tau).norm() / tau.norm());
    }
    println!(
        "‖J M⁻¹ N_dynᵀ τ₀‖/‖J M⁻¹ τ₀‖ = {:.1e}, ‖N_dynᵀ Jᵀw‖/‖Jᵀw‖ = {:.1e}, idempotence {:.1e} \
         (limit 1e-9 each)",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&e| e < 1e-9));
}

/// Issue 17: the holonomic base has the same inertia along x and y. The carriage between its
/// two prismatic joints is a virtual link (1 g); the base's mass sits on the platform, which
/// moves in x and y. So M[base_x, base_x] and M[base_y, base_y] (the whole robot's mass) differ
/// by the carriage's gram, at any configuration, in our CRBA and in rapier's multibody.
#[test]
fn the_base_has_the_same_inertia_along_x_and_y() {
    let m = common::model();
    let x_wr = common::placement();
    let total: f64 = m.bodies.iter().map(|b| b.mass).sum();
    for seed in SEEDS {
        let (q, _, _) = common::random_state(&m, seed);
        let mass = crba(&m, &x_wr, &q);
        println!(
            "seed {seed}: M_xx = {:.6} kg, M_yy = {:.6} kg (total {total:.3} kg)",
            mass[(0, 0)],
            mass[(1, 1)]
        );
        assert!((mass[(0, 0)] - total).abs() < 1e-9);
        assert!((mass[(0, 0)] - mass[(1, 1)]).abs() <= 1e-3 + 1e-9);
    }
}
