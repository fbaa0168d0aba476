//! Bad scenes are rejected before anything runs, with a message naming the file, the key and
//! what was expected.

mod common;

use comanip::scene::Scene;

/// Loads `scenes/hold.toml` with overrides, expecting an error; returns its text.
fn rejected(overrides: &[&str]) -> String {
    let path = common::repo().join("scenes/hold.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let err = match Scene::load(&path, &o) {
        Err(e) => e.to_string(),
        Ok(scene) => match comanip::setup::build(&scene) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("scene with {overrides:?} was accepted"),
        },
    };
    println!("{overrides:?} -> {err}");
    assert!(
        err.contains("scenes/hold.toml"),
        "message names the file: {err}"
    );
    err
}

fn rejected_text(text: &str) -> String {
    let err = Scene::from_toml_str(text, "bad.toml", "bad", ".".into(), &[])
        .unwrap_err()
        .to_string();
    println!("{text:?} -> {err}");
    assert!(err.starts_with("bad.toml: "), "{err}");
    err
}

#[test]
fn unknown_key() {
    let e = rejected_text("[team]\nn = 3\nrobot_count = 4\n");
    assert!(
        e.contains("`team.robot_count`")
            && e.contains("unknown field `robot_count`")
            && e.contains("expected one of"),
        "{e}"
    );
    // `team.robots` is the per-robot tables: a number there is the wrong type, by name.
    let e = rejected_text("[team]\nn = 3\nrobots = 4\n");
    assert!(
        e.contains("`team.robots`") && e.contains("expected a sequence"),
        "{e}"
    );
    let e = rejected(&["physics.substep=2"]);
    assert!(
        e.contains("`physics.substep`") && e.contains("unknown field `substep`"),
        "{e}"
    );
}

#[test]
fn wrong_type() {
    let e = rejected(&["team.n=\"three\""]);
    assert!(e.contains("`team.n`") && e.contains("invalid type"), "{e}");
    let e = rejected_text("duration_s = [1]\n");
    assert!(
        e.contains("`duration_s`") && e.contains("expected f64"),
        "{e}"
    );
}

#[test]
fn invalid_toml_names_the_line() {
    let e = rejected_text("name = \"x\"\n[team\n");
    assert!(e.contains("not valid TOML") && e.contains("line 2"), "{e}");
}

#[test]
fn too_few_robots() {
    let e = rejected(&["team.n=1"]);
    assert!(
        e.contains("`team.n`") && e.contains("at least 2 robots"),
        "{e}"
    );
}

#[test]
fn disconnected_graph() {
    let e = rejected(&[
        "team.n=4",
        "graph.topology=\"edges\"",
        "graph.edges=[[1,2],[3,4]]",
    ]);
    assert!(
        e.contains("`graph`") && e.contains("connected") && e.contains("[[1, 2], [3, 4]]"),
        "{e}"
    );
}

#[test]
fn unknown_topology() {
    let e = rejected(&["graph.topology=\"mesh\""]);
    assert!(
        e.contains("`graph.topology`") && e.contains("\"line\""),
        "{e}"
    );
}

#[test]
fn leader_out_of_range() {
    let e = rejected(&["team.leader=4"]);
    assert!(
        e.contains("`team.leader`") && e.contains("between 1 and 3"),
        "{e}"
    );
    let e = rejected(&["team.leader=0"]);
    assert!(e.contains("`team.leader`"), "{e}");
}

#[test]
fn negative_mass() {
    let e = rejected(&["object.mass_kg=-5.0"]);
    assert!(e.contains("`object.mass_kg`") && e.contains("> 0"), "{e}");
}

#[test]
fn grasp_outside_the_object() {
    let e = rejected(&["team.grasps_m=[[1.0,0.0,0.0],[-0.5,0.86,0.0],[-0.5,-0.86,0.2]]"]);
    assert!(
        e.contains("`team.grasps_m[2]`") && e.contains("outside the object"),
        "{e}"
    );
    let e = rejected(&["human.grasp_point_m=[0.0,1.5,0.0]"]);
    assert!(
        e.contains("`human.grasp_point_m`") && e.contains("outside"),
        "{e}"
    );
}

#[test]
fn unreachable_grasp() {
    // Beyond the reach from the shoulder: refused before IK, with the reach.
    let e = rejected(&["team.formation.standoff_m=3.0"]);
    assert!(
        e.contains("`team.formation.standoff_m`")
            && e.contains("cannot reach")
            && e.contains("beyond the arm's reach of 1.459 m")
            && e.contains("joint `j2`"),
        "{e}"
    );
    let e = rejected(&["object.position_m=[0.0,0.0,2.6]"]);
    assert!(e.contains("cannot reach"), "{e}");
    // Within the reach, but not at that orientation: refused by the IK, with how far it got.
    let e = rejected(&["team.formation.standoff_m=0.3"]);
    assert!(
        e.contains("`team.formation.standoff_m`") && e.contains("IK stops"),
        "{e}"
    );
}

#[test]
fn wrong_number_of_gains() {
    let e = rejected(&["gains.hold.kp=[1.0,2.0]"]);
    assert!(
        e.contains("`gains.hold.kp`") && e.contains("expected 8 values"),
        "{e}"
    );
}

#[test]
fn bad_schedule() {
    let e = rejected(&["human.stiffness.x=[[1.0,10.0],[0.5,20.0]]"]);
    assert!(
        e.contains("`human.stiffness.x`") && e.contains("must not decrease"),
        "{e}"
    );
}

#[test]
fn bad_override_syntax() {
    let e = rejected(&["team.n"]);
    assert!(e.contains("key=value"), "{e}");
}

#[test]
fn missing_file() {
    let err = Scene::load(std::path::Path::new("scenes/does_not_exist.toml"), &[]).unwrap_err();
    println!("{err}");
    assert!(
        err.to_string().contains("does_not_exist.toml") && err.to_string().contains("cannot read")
    );
}

#[test]
fn defaults_are_the_papers_table_2() {
    // An empty file is the paper's setup: N = 3, line graph, leader 1, Table 2 gains.
    let s = Scene::from_toml_str("", "empty.toml", "empty", ".".into(), &[]).unwrap();
    assert_eq!(
        (s.team.n, s.team.leader, s.graph.topology.as_str()),
        (3, 1, "line")
    );
    assert_eq!(
        (
            s.gains.wrench.k_theta,
            s.gains.wrench.gamma,
            s.gains.leader.lambda,
            s.gains.leader.p0
        ),
        (800.0, 300.0, 0.998, 1e4)
    );
    assert_eq!(
        (
            s.gains.follower.mu1,
            s.gains.follower.mu2,
            s.gains.adaptive.k_f,
            s.gains.leader.r_v,
            s.gains.leader.r_h
        ),
        (30.0, 25.0, 0.5, 0.1, 0.5)
    );
    assert_eq!(s.gains.leader.q_rd[0], 2500.0);
    assert_eq!(
        (s.object.mass_kg, s.object.radius_m, s.object.height_m),
        (5.0, 1.0, 0.05)
    );
    assert_eq!(s.object.position_m, [0.0, 0.0, 0.94]);
    // And the paper scene file says the same.
    let p = common::hold_scene(&[]);
    assert_eq!(p.gains.leader.q_rd, s.gains.leader.q_rd);
    assert_eq!(p.gains.leader.m_v, s.gains.leader.m_v);
}

#[test]
fn unknown_choice_names_the_allowed_values() {
    let e = rejected(&["team.low_level=\"pid\""]);
    assert!(
        e.contains("`team.low_level`") && e.contains("\"adaptive\""),
        "{e}"
    );
    let e = rejected(&["team.leader_layer=\"human\""]);
    assert!(
        e.contains("`team.leader_layer`") && e.contains("\"shared_control\""),
        "{e}"
    );
    let e = rejected(&["trajectory.kind=\"square\""]);
    assert!(
        e.contains("`trajectory.kind`") && e.contains("\"circle\""),
        "{e}"
    );
}

#[test]
fn inconsistent_gains() {
    let e = rejected(&["trajectory.kind=\"circle\"", "trajectory.ramp_s=1.0"]);
    assert!(
        e.contains("`gains.lqt_feedforward`") && e.contains("ramp_s"),
        "{e}"
    );
    let e = rejected(&["gains.k_theta=2000.0"]);
    assert!(
        e.contains("`gains.k_theta`") && e.contains("oscillate"),
        "{e}"
    );
    let e = rejected(&["gains.lambda=1.5"]);
    assert!(e.contains("`gains.lambda`"), "{e}");
    let e = rejected(&["gains.observer_bandwidth=200.0"]);
    assert!(
        e.contains("`gains.observer_bandwidth`") && e.contains("unstable"),
        "{e}"
    );
}

/// The Section 5 shorthands are checked under their own key, and they do set the entries of
/// Q_r,d and M_v they stand for (and no others).
#[test]
fn sweep_shorthands() {
    let e = rejected(&["gains.q_rp=-1.0"]);
    assert!(e.contains("`gains.q_rp`") && e.contains("> 0"), "{e}");
    let e = rejected(&["gains.m_vp=0.0"]);
    assert!(e.contains("`gains.m_vp`") && e.contains("> 0"), "{e}");
    let e = rejected(&["gains.virtual_accel_limit_mps2=-1.0"]);
    assert!(e.contains("≥ 0"), "{e}");
    let e = rejected(&["gains.virtual_accel_limit_mps2=-1.0"]);
    assert!(e.contains("`gains.virtual_accel_limit_mps2`"), "{e}");
    let s = common::hold_scene(&["gains.q_rp=500.0", "gains.m_vp=50.0"]);
    let q = s.gains.leader.q_rd;
    assert_eq!([q[0], q[1], q[2], q[6], q[7], q[8]], [500.0; 6]);
    assert_eq!([q[3], q[4], q[5], q[9], q[10], q[11]], [10.0; 6]);
    assert_eq!(s.gains.leader.m_v, [50.0, 50.0, 50.0, 1.0, 1.0, 1.0]);
}

#[test]
fn human_share_needs_the_model_share() {
    let e = rejected(&["gains.human_share_filter_s=0.2"]);
    assert!(
        e.contains("`gains.human_share_filter_s`") && e.contains("\"model\" only"),
        "{e}"
    );
    let e = rejected(&[
        "gains.external_share=\"model\"",
        "gains.human_share_filter_s=-0.2",
    ]);
    assert!(e.contains("≥ 0"), "{e}");
}

/// Regressions (issue 11): sizes and numbers that used to panic, abort or run for minutes are
/// refused with the key and the allowed range; non-finite and negative gains are refused
/// where they were accepted; NaN positions are blamed on their own key.
#[test]
fn bounds_on_sizes_and_numbers() {
    for (set, key) in [
        ("team.n=9223372036854775807", "`team.n`"),
        ("team.n=100000", "`team.n`"),
        (
            "gains.observer_bandwidth=1e10",
            "`gains.observer_bandwidth`",
        ),
        ("physics.dt_s=1e-308", "`physics.dt_s`"),
        ("physics.substeps=1000000", "`physics.substeps`"),
        ("physics.pgs_iterations=1000000", "`physics.pgs_iterations`"),
        ("duration_s=1e-9", "`duration_s`"),
        ("duration_s=1e12", "`duration_s`"),
        ("gains.k_gamma=-1", "`gains.k_gamma`"),
        ("gains.t_h=nan", "`gains.t_h`"),
        ("gains.w_hd=inf", "`gains.w_hd`"),
        ("gains.kappa=inf", "`gains.kappa`"),
        (
            "gains.admittance_filter_s=-0.1",
            "`gains.admittance_filter_s`",
        ),
        ("physics.joint_friction=inf", "`physics.joint_friction`"),
        ("gains.consensus_order=3", "`gains.consensus_order`"),
        ("gains.gamma=-1", "`gains.gamma`"),
        ("gains.d_v=[1,1,1,1,1,-1]", "`gains.d_v`"),
        ("gains.q_rd=[1,1,1,1,1,1,1,1,1,1,1,nan]", "`gains.q_rd`"),
        (
            "human.desired_position_m=[nan,0,0]",
            "`human.desired_position_m`",
        ),
        ("trajectory.centre_m=[0,inf,0]", "`trajectory.centre_m`"),
        ("object.position_m=[nan,0,0.94]", "`object.position_m`"),
        ("team.ik_seed=[0,0,0,nan,0,0,0,0]", "`team.ik_seed`"),
        ("graph.delay_ticks=1000000000", "`graph.delay_ticks`"),
        ("team.formation.phase_deg=nan", "`team.formation.phase_deg`"),
        ("gains.k_c=inf", "`gains.k_c`"),
        (
            "gains.external_share_filter_s=-1",
            "`gains.external_share_filter_s`",
        ),
    ] {
        let e = rejected(&[set]);
        assert!(e.contains(key), "{set}: {e}");
    }
}

/// Regression (issue 11): the scene's name is the default output folder under runs/; a name
/// with a path in it wrote outside runs/.
#[test]
fn the_name_is_a_plain_folder_name() {
    for name in ["\"../escape\"", "\"/tmp/anywhere\"", "\"..\"", "\"\""] {
        let e = rejected(&[&format!("name={name}")]);
        assert!(e.contains("`name`"), "{e}");
    }
}

/// Regression (issue 11): URDF inertial and joint data must be physical and finite; each
/// refusal names the link or joint (a NaN limit used to panic, a negative mass or an
/// indefinite inertia to run and diverge).
#[test]
fn urdf_data_must_be_physical() {
    let text =
        std::fs::read_to_string(common::repo().join("assets/urdf/mobile_smart_six.urdf")).unwrap();
    let inertia = r#"<inertia ixx="14.167" ixy="0" ixz="0" iyy="14.167" iyz="0" izz="26.667"/>"#;
    let limit = r#"<limit lower="-1.484" upper="2.705" effort="2000" velocity="2.793"/>"#;
    let origin = r#"<origin xyz="0.15 0 0.45" rpy="0 0 0"/>"#;
    for (from, to, names) in [
        (
            r#"<mass value="250"/>"#,
            r#"<mass value="-250"/>"#,
            "`platform`",
        ),
        (
            r#"<mass value="250"/>"#,
            r#"<mass value="nan"/>"#,
            "`platform`",
        ),
        (
            inertia,
            r#"<inertia ixx="-14.167" ixy="0" ixz="0" iyy="14.167" iyz="0" izz="26.667"/>"#,
            "`platform`",
        ),
        (
            inertia,
            r#"<inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="26.667"/>"#,
            "triangle",
        ),
        (
            inertia,
            r#"<inertia ixx="inf" ixy="0" ixz="0" iyy="14.167" iyz="0" izz="26.667"/>"#,
            "`platform`",
        ),
        (
            limit,
            r#"<limit lower="nan" upper="2.705" effort="2000" velocity="2.793"/>"#,
            "`j2`",
        ),
        (
            limit,
            r#"<limit lower="-1.484" upper="2.705" effort="-5" velocity="2.793"/>"#,
            "`j2`",
        ),
        (origin, r#"<origin xyz="nan 0 0.45" rpy="0 0 0"/>"#, "`j2`"),
    ] {
        assert!(text.contains(from), "{from}");
        let bad = text.replacen(from, to, 1);
        let e = comanip::model::Model::from_urdf_str(&bad, "bad.urdf")
            .map(|_| ())
            .unwrap_err()
            .to_string();
        println!("{to} -> {e}");
        assert!(e.starts_with("bad.urdf") && e.contains(names), "{e}");
    }
}

/// Regressions (issue 11): a table given as an array (`gains = []` reset every gain,
/// `physics = [...]` set fields by position), an override with a line break (it was cut
/// there), and robots sharing a grasp point are refused, by key.
#[test]
fn tables_are_tables_lines_are_lines_grasps_are_apart() {
    for (set, key) in [
        ("gains=[]", "`gains`"),
        ("physics=[\"analytic\",0.0005]", "`physics`"),
        ("team.formation=[1]", "`team.formation`"),
        ("gains.hold=[]", "`gains.hold`"),
        ("gains.k_f=0.5\n1.0", "`gains.k_f`"),
        (
            "team.grasps_m=[[1,0,0],[1,0,0],[-1,0,0]]",
            "`team.grasps_m`",
        ),
    ] {
        let e = rejected(&[set]);
        assert!(e.contains(key), "{set}: {e}");
    }
    // The same inside a scene file.
    let e = rejected_text("gains = [1.0]\n");
    assert!(e.contains("`gains`"), "{e}");
}

/// The `[gains]` table is each controller's own parameter block flattened side by side
/// (issue 12): an error inside a block still names its own key, and a key no block reads is
/// refused with every key that is read.
#[test]
fn an_error_inside_a_gains_block_names_its_key() {
    for (set, key, text) in [
        ("gains.k_f=\"fast\"", "`gains.k_f`", "expected f64"),
        ("gains.mu2=true", "`gains.mu2`", "expected f64"),
        ("gains.k_theta=[1]", "`gains.k_theta`", "expected f64"),
        (
            "gains.follower_observer=\"x\"",
            "`gains.follower_observer`",
            "\"relay\"",
        ),
        ("gains.q_rd=[1,2]", "`gains.q_rd`", "length 12"),
        (
            "gains.confidence_latch=3",
            "`gains.confidence_latch`",
            "boolean",
        ),
        ("gains.k_ff=1", "`gains.k_ff`", "unknown field `k_ff`"),
    ] {
        let e = rejected(&[set]);
        assert!(e.contains(key) && e.contains(text), "{set}: {e}");
    }
    let e = rejected(&["gains.k_ff=1"]);
    for k in [
        "`q_rp`",
        "`k_f`",
        "`mu1`",
        "`k_theta`",
        "`hold`",
        "`robot_model_error`",
    ] {
        assert!(e.contains(k), "{k} missing from: {e}");
    }
}
