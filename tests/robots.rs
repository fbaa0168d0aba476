//! Bring your own robot (issue 30): third-party URDFs in minimal scenes, the values derived
//! from a URDF against their closed forms, the loader's repairs (balanced inertias, locked
//! mimic joints, massless links), mesh lookup and its stand-ins, and other bases.

use std::path::PathBuf;

use comanip::math::{Iso3, Vec3};
use comanip::model::{LoadOptions, Model, Shape, derive};
use comanip::scene::{InertiaPolicy, Scene};

mod common;

/// The `<limit>` of a joint the tests do not care about.
const LIMITS: &str = r#"lower="-1" upper="1" effort="10" velocity="1""#;

/// A public arm of assets/robots: its URDF and its tool link.
struct Arm {
    urdf: &'static str,
    tool: &'static str,
}

const IIWA: Arm = Arm {
    urdf: "assets/robots/kuka_iiwa/model.urdf",
    tool: "lbr_iiwa_link_7",
};
const PANDA: Arm = Arm {
    urdf: "assets/robots/franka_panda/panda.urdf",
    tool: "panda_grasptarget",
};
const XARM6: Arm = Arm {
    urdf: "assets/robots/xarm6/xarm6_robot.urdf",
    tool: "link6",
};

/// Writes `text` as a scene file in a fresh folder of target/test-runs and loads it.
fn scene_file(name: &str, text: &str, overrides: &[&str]) -> Result<Scene, String> {
    let dir = common::out_dir(name);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(&path, &o).map_err(|e| e.to_string())
}

/// The issue's minimal scene: the URDF, the tool link and a small object, nothing else.
fn minimal(arm: &Arm, extra: &str) -> String {
    format!(
        "name = \"minimal\"\nduration_s = 2.0\n[team]\nurdf = {:?}\ntool_frame = {:?}\n{extra}\n\
         [object]\nmass_kg = 1.0\nradius_m = 0.3\n",
        common::repo().join(arm.urdf).display().to_string(),
        arm.tool
    )
}

fn loaded(path: &str, options: &LoadOptions) -> comanip::model::Loaded {
    Model::load_urdf_file(&common::repo().join(path), options).expect("loads")
}

/// Item 1: a scene that names only the URDF, the tool frame and an object sets up, derives
/// every per-joint value, and holds the object for 2 s (grasps within 1e-5 m, the object
/// within 1e-4 m of where it started).
#[test]
fn a_minimal_scene_runs_each_public_arm() {
    for (arm, name) in [(&IIWA, "iiwa"), (&PANDA, "panda")] {
        let scene = scene_file(&format!("minimal_{name}"), &minimal(arm, ""), &[]).unwrap();
        let report = comanip::setup::check(&scene).expect("sets up");
        for key in [
            "team.ik_seed",
            "gains.hold.kp",
            "gains.hold.kd",
            "team.formation.standoff_m",
        ] {
            assert!(
                report.contains(&format!("from the robot: {key}")),
                "{name}: {key} not derived:\n{report}"
            );
        }
        let (s, m) = common::run_scene(scene, &format!("minimal_{name}_run"));
        let moved = m
            .column("plots/object/displacement_m")
            .iter()
            .fold(0.0f64, |a, &b| a.max(b));
        println!(
            "{name}: {} — max grasp separation {:.2e} m (limit 1e-5), object moved {moved:.2e} m \
             (limit 1e-4)",
            s.status, s.max_grasp_separation_m
        );
        assert_eq!(s.status, "completed");
        assert!(s.max_grasp_separation_m < 1e-5);
        assert!(moved < 1e-4);
    }
}

/// Item 1: a value the scene gives wins, and a wrong length is refused naming the key and
/// the URDF's joints.
#[test]
fn a_given_value_wins_and_a_wrong_length_is_refused() {
    let text = minimal(&IIWA, "ik_seed = [0.0, 0.5, 0.0, 1.5, 0.0, 1.0, 0.0]");
    let scene = scene_file("given_seed", &text, &["gains.hold.kp=[1,2,3,4,5,6,7]"]).unwrap();
    let robot = comanip::setup::robot::robots(&scene).unwrap().remove(0);
    assert_eq!(
        robot.ik_starts,
        vec![vec![0.0, 0.5, 0.0, 1.5, 0.0, 1.0, 0.0]]
    );
    assert_eq!(robot.hold.kp, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    assert!(!robot.derived.contains(&"team.ik_seed"));
    assert!(robot.derived.contains(&"gains.hold.kd"));
    let scene = scene_file("bad_seed", &minimal(&IIWA, "ik_seed = [0.0, 0.0]"), &[]).unwrap();
    let e = comanip::setup::check(&scene).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("`team.ik_seed`") && e.contains("expected 7 values"));
    assert!(e.contains("lbr_iiwa_joint_7"));
}

/// A URDF `<link>` of mass `m` with inertia `i` about each axis at `com`.
fn link(name: &str, m: f64, i: f64, com: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{m}"/>
          <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>"#
    )
}

/// A URDF `<joint>` from `parent` to `child` along `axis`, with its `<limit>` attributes and
/// any extra tags.
fn joint(
    name: &str,
    kind: &str,
    parent: &str,
    child: &str,
    axis: &str,
    limits: &str,
    extra: &str,
) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
          <axis xyz="{axis}"/><limit {limits}/>{extra}</joint>"#
    )
}

/// A one-joint URDF: a link of mass `m` on a joint of `kind` with the given limits and effort,
/// its centre of mass `l` from the axis, and its own inertia `i` about every axis.
fn one_joint(kind: &str, limits: &str, m: f64, l: f64, i: f64) -> String {
    format!(
        r#"<robot name="one"><link name="base"/>{}{}</robot>"#,
        joint("j", kind, "base", "arm", "0 0 1", limits, ""),
        link("arm", m, i, &format!("{l} 0 0"))
    )
}

/// Item 1's formulas against closed forms: the seed is mid-range (0 without limits), K_p =
/// min(effort/0.1, M ω_max²) with ω_max = 0.1/dt, K_d = 2√(K_p M) where M = m l² + I about a
/// revolute axis and m along a prismatic one.
#[test]
fn derived_values_follow_their_closed_forms() {
    let dt = 1e-3;
    // Revolute, effort-limited: M = 2·0.5² + 0.01 = 0.51; K_p = 40/0.1 = 400 < 0.51·1e4.
    let rev = Model::from_urdf_str(
        &one_joint(
            "revolute",
            r#"lower="-1" upper="2" effort="40" velocity="1""#,
            2.0,
            0.5,
            0.01,
        ),
        "rev",
    )
    .unwrap();
    let (kp, kd) = derive::hold_gains(&rev, &[0.0], dt);
    let (m, want_kp): (f64, f64) = (2.0 * 0.25 + 0.01, 400.0);
    println!(
        "revolute: K_p {} (want {want_kp}), K_d {} (want {})",
        kp[0],
        kd[0],
        2.0 * (want_kp * m).sqrt()
    );
    assert!((kp[0] - want_kp).abs() < 1e-9);
    assert!((kd[0] - 2.0 * (want_kp * m).sqrt()).abs() < 1e-9);
    assert_eq!(derive::ik_seed(&rev), vec![0.5]);
    // Prismatic, inertia-capped: M = 3; effort 1e6 → K_p = 3·(0.1/dt)² = 3e4.
    let pri = Model::from_urdf_str(
        &one_joint(
            "prismatic",
            r#"lower="0.2" upper="0.6" effort="1e6" velocity="1""#,
            3.0,
            0.0,
            0.01,
        ),
        "pri",
    )
    .unwrap();
    let (kp, kd) = derive::hold_gains(&pri, &[0.4], dt);
    println!(
        "prismatic: K_p {} (want 3e4), K_d {} (want {})",
        kp[0],
        kd[0],
        2.0 * (3e4f64 * 3.0).sqrt()
    );
    assert!((kp[0] - 3e4).abs() < 1e-6);
    assert!((kd[0] - 2.0 * (3e4f64 * 3.0).sqrt()).abs() < 1e-9);
    assert!((derive::ik_seed(&pri)[0] - 0.4).abs() < 1e-15);
    // Continuous: no limits, the seed is 0.
    let cont = Model::from_urdf_str(
        &one_joint("continuous", r#"effort="10" velocity="1""#, 1.0, 0.3, 0.01),
        "cont",
    )
    .unwrap();
    assert_eq!(derive::ik_seed(&cont), vec![0.0]);
    // Standoff: a shoulder at (0.1, 0, 0.5), reach 1, grasp at z = 0.8: 0.1 + √(0.7² − 0.3²).
    let s = derive::standoff(&Vec3::new(0.1, 0.0, 0.5), 1.0, 0.8);
    let want = 0.1 + (0.49f64 - 0.09).sqrt();
    println!("standoff {s} (want {want})");
    assert!((s - want).abs() < 1e-12);
}

/// Item 1, on the paper's robot: the URDF-derived standoff and reach put the built-in Smart SiX
/// within 10 % of its hand-tuned 1.2 m, and with every value derived (the URDF named as a
/// file, so none of the built-in's tuned values applies) it still holds the paper's 5 kg
/// object for 2 s.
#[test]
fn the_derivation_holds_the_paper_robot_near_its_tuned_values() {
    let urdf = common::repo().join("assets/urdf/mobile_smart_six.urdf");
    let text = format!(
        "name = \"derived_smart_six\"\nduration_s = 2.0\n[team]\nurdf = {:?}\n",
        urdf.display().to_string()
    );
    let scene = scene_file("derived_smart_six", &text, &[]).unwrap();
    let robot = comanip::setup::robot::robots(&scene).unwrap().remove(0);
    println!("{}", robot.report());
    println!(
        "derived standoff {:.4} m (tuned 1.2 m), reach {:.4} m",
        robot.standoff_m, robot.reach_m
    );
    assert_eq!(robot.base_joints, 2);
    assert!((robot.standoff_m - 1.2).abs() < 0.12);
    let (s, _) = common::run_scene(scene, "derived_smart_six_run");
    println!(
        "{}: max grasp separation {:.2e} m",
        s.status, s.max_grasp_separation_m
    );
    assert_eq!(s.status, "completed");
    assert!(s.max_grasp_separation_m < 1e-5);
}

/// Item 4: the xArm6's link2 is refused by default, with the repair named; `balance` raises its
/// two smaller principal moments equally until the largest is their sum, and says so.
#[test]
fn an_unphysical_inertia_is_refused_or_balanced() {
    // The closed form: [1, 2, 5] has an excess of 2, so each smaller moment rises by 1.
    assert_eq!(
        comanip::model::balanced_moments([1.0, 2.0, 5.0]),
        [2.0, 3.0, 5.0]
    );
    assert_eq!(
        comanip::model::balanced_moments([2.0, 3.0, 4.0]),
        [2.0, 3.0, 4.0]
    );
    let path = common::repo().join(XARM6.urdf);
    let e = Model::load_urdf_file(&path, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    println!("{e}");
    assert!(e.contains("link `link2`") && e.contains("triangle inequality"));
    assert!(e.contains("team.inertia = \"balance\""));
    let options = LoadOptions {
        inertia: InertiaPolicy::Balance,
        ..LoadOptions::default()
    };
    let l = loaded(XARM6.urdf, &options);
    let notes: Vec<&String> = l.notes.iter().filter(|n| n.contains("balanced")).collect();
    println!("{notes:#?}");
    // The refusal names the first; link3 breaks it too (0.0020 + 0.0043 < 0.0073).
    assert_eq!(notes.len(), 2, "link2 and link3 need it");
    assert!(notes[0].contains("link `link2`") && notes[1].contains("link `link3`"));
    // Every body now is a rigid body's inertia.
    for b in &l.model.bodies {
        let mut p: Vec<f64> = b.inertia.symmetric_eigenvalues().iter().copied().collect();
        p.sort_by(f64::total_cmp);
        assert!(
            p[0] > 0.0 && p[2] <= p[0] + p[1] + 1e-12 * p[2],
            "{}: {p:?}",
            b.name
        );
    }
    // The scene key reaches the loader, and the balanced arm is a minimal scene that sets up.
    let scene = scene_file(
        "xarm_balance",
        &minimal(&XARM6, "inertia = \"balance\""),
        &[],
    )
    .unwrap();
    let report = comanip::setup::check(&scene).expect("sets up");
    assert!(report.contains("balanced"), "{report}");
}

/// Item 4: a link with zero mass and a non-zero inertia (the Panda's `panda_grasptarget`, the
/// iiwa's root) is a frame: its inertia is not used, and a note says so.
#[test]
fn a_massless_link_is_a_frame() {
    let l = loaded(PANDA.urdf, &LoadOptions::default());
    assert!(
        l.notes
            .iter()
            .any(|n| n.contains("`panda_grasptarget`: mass 0"))
    );
    assert!(l.model.frame_id("panda_grasptarget").is_some());
    // The hand's body weighs what its massive links do: link7 0.2 + hand 0.81 + fingers
    // 2 × 0.1 (locked onto it), not a gram more.
    let body = l.model.bodies.last().unwrap();
    println!("{}: {} kg", body.name, body.mass);
    assert!((body.mass - (0.2 + 0.81 + 0.2)).abs() < 1e-12);
    let l = loaded(IIWA.urdf, &LoadOptions::default());
    assert!(
        l.notes
            .iter()
            .any(|n| n.contains("`lbr_iiwa_link_0`: mass 0"))
    );
}

/// Item 2: a gripper's mimic joints and the joint they mimic are locked, the mimic at
/// multiplier · q_master + offset; `locked_joints` locks any joint; an unknown name is refused.
#[test]
fn mimic_and_named_joints_are_locked() {
    let l = loaded(PANDA.urdf, &LoadOptions::default());
    assert_eq!(l.model.ndof(), 7, "the Panda's fingers are locked");
    assert!(
        l.notes
            .iter()
            .any(|n| n.contains("`panda_finger_joint2` is locked"))
    );
    // A mimic with multiplier 2 and offset 0.01 of a master locked at 0.05 (0 clamped into
    // [0.05, 0.2]) sits at 0.11 along its axis.
    let urdf = format!(
        r#"<robot name="g"><link name="base"/>{}{}{}{}{}{}</robot>"#,
        joint("arm", "revolute", "base", "palm", "0 0 1", LIMITS, ""),
        link("palm", 1.0, 0.01, "0 0 0"),
        joint(
            "master",
            "prismatic",
            "palm",
            "f1",
            "1 0 0",
            r#"lower="0.05" upper="0.2" effort="10" velocity="1""#,
            ""
        ),
        link("f1", 0.1, 1e-4, "0 0 0"),
        joint(
            "slave",
            "prismatic",
            "palm",
            "f2",
            "0 1 0",
            r#"lower="0" upper="0.5" effort="10" velocity="1""#,
            r#"<mimic joint="master" multiplier="2" offset="0.01"/>"#
        ),
        link("f2", 0.1, 1e-4, "0 0 0"),
    );
    let m = Model::from_urdf_str(&urdf, "gripper").unwrap();
    assert_eq!(m.ndof(), 1);
    let at = |name: &str| m.frames[m.frame_id(name).unwrap()].x_bf.translation.vector;
    println!("f1 at {:?}, f2 at {:?}", at("f1"), at("f2"));
    assert!((at("f1") - Vec3::new(0.05, 0.0, 0.0)).norm() < 1e-15);
    assert!((at("f2") - Vec3::new(0.0, 0.11, 0.0)).norm() < 1e-15);
    // A named joint is locked too; a name the URDF lacks is refused naming the key.
    let options = LoadOptions {
        locked_joints: vec!["lbr_iiwa_joint_7".into()],
        ..LoadOptions::default()
    };
    assert_eq!(loaded(IIWA.urdf, &options).model.ndof(), 6);
    let scene = scene_file(
        "locked_unknown",
        &minimal(&IIWA, "locked_joints = [\"elbow\"]"),
        &[],
    )
    .unwrap();
    let e = comanip::setup::check(&scene).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("`team.locked_joints`") && e.contains("`elbow`"));
}

/// Item 7: tags urdf-rs does not model (`<transmission>`, `<gazebo>`, a vendor's own) are
/// ignored: the built-in URDF with all three added is the same model.
#[test]
fn unknown_tags_are_ignored() {
    let text =
        std::fs::read_to_string(common::repo().join("assets/urdf/mobile_smart_six.urdf")).unwrap();
    let extra = r#"<transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
        <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
        <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
      <gazebo><plugin filename="libgazebo_ros_control.so" name="c"/></gazebo>
      <vendor_calibration offset="0.1"/></robot>"#;
    let with = text.replace("</robot>", extra);
    let a = Model::from_urdf_str(&text, "plain").unwrap();
    let b = Model::from_urdf_str(&with, "tagged").unwrap();
    assert_eq!(a.ndof(), b.ndof());
    for (x, y) in a.bodies.iter().zip(&b.bodies) {
        assert_eq!((x.mass, x.com, x.inertia), (y.mass, y.com, y.inertia));
    }
}

/// Item 3: `package://NAME/…` resolves through the package path first and then the URDF's own
/// folder tree; a mesh that is not found is a note and a stand-in (the collision primitive, or
/// the inertia box, whose sides give back the link's inertia), never a refusal.
#[test]
fn meshes_resolve_or_stand_in() {
    // The xArm6's `package://xarm_description/…` under its folder.
    let options = LoadOptions {
        inertia: InertiaPolicy::Balance,
        ..LoadOptions::default()
    };
    let l = loaded(XARM6.urdf, &options);
    let meshes: Vec<&PathBuf> = l
        .model
        .visuals
        .iter()
        .filter_map(|v| match &v.shape {
            Shape::Mesh { path, .. } => Some(path),
            _ => None,
        })
        .collect();
    println!("{} meshes, e.g. {}", meshes.len(), meshes[0].display());
    assert_eq!(meshes.len(), 7, "base and six links");
    assert!(meshes.iter().all(|p| p.is_file()));
    // The package path wins over the URDF's tree.
    let dir = common::out_dir("package_path");
    let pkg = dir.join("xarm_description/meshes/xarm6/visual");
    std::fs::create_dir_all(&pkg).unwrap();
    let src = common::repo().join("assets/robots/xarm6/xarm_description/meshes/xarm6/visual");
    for f in std::fs::read_dir(&src).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, pkg.join(f.file_name().unwrap())).unwrap();
    }
    let l2 = loaded(
        XARM6.urdf,
        &LoadOptions {
            package_path: vec![dir.clone()],
            ..options.clone()
        },
    );
    let first = l2.model.visuals.iter().find_map(|v| match &v.shape {
        Shape::Mesh { path, .. } => Some(path.clone()),
        _ => None,
    });
    assert!(first.unwrap().starts_with(&dir));
    // The Panda's visual meshes are not shipped: each link is its inertia box, with a note.
    let l = loaded(PANDA.urdf, &LoadOptions::default());
    let missing = l
        .notes
        .iter()
        .filter(|n| n.contains("is not found"))
        .count();
    println!("panda: {missing} stand-ins");
    assert_eq!(missing, 11);
    assert!(
        l.model
            .visuals
            .iter()
            .all(|v| matches!(v.shape, Shape::Box { .. }))
    );
    // A box stand-in gives back its link's inertia: sides (a, b, c) of mass m have
    // I_x = m (b² + c²)/12.
    let urdf = format!(
        r#"<robot name="b"><link name="base"/>{}
        <link name="l"><inertial><mass value="12"/><inertia ixx="5" ixy="0" ixz="0" iyy="10" iyz="0" izz="13"/></inertial>
          <visual><geometry><mesh filename="package://nowhere/l.dae"/></geometry></visual></link></robot>"#,
        joint("j", "revolute", "base", "l", "0 0 1", LIMITS, "")
    );
    let l = Model::load_urdf_str(&urdf, "box", None, &LoadOptions::default()).unwrap();
    let Shape::Box { size } = l.model.visuals[0].shape else {
        panic!("a box stands in")
    };
    let mut size = size;
    size.sort_by(f64::total_cmp);
    let i = |b: f64, c: f64| 12.0 * (b * b + c * c) / 12.0;
    println!(
        "inertia box {size:?}: I = {}, {}, {}",
        i(size[1], size[2]),
        i(size[0], size[2]),
        i(size[0], size[1])
    );
    // The largest side pairs with the smallest moment.
    assert!((i(size[1], size[2]) - 13.0).abs() < 1e-9);
    assert!((i(size[0], size[2]) - 10.0).abs() < 1e-9);
    assert!((i(size[0], size[1]) - 5.0).abs() < 1e-9);
    assert!(l.notes[0].contains("not found") && l.notes[0].contains("inertia box"));
}

/// Item 2: bases other than the holonomic x/y one. A fixed-base arm has no base joints; a
/// planar base (x, y, yaw: the built-in with a yaw joint added) keeps x and y out of the IK
/// and holds; a gantry of prismatic joints only reaches with all of them.
#[test]
fn fixed_planar_and_prismatic_bases_set_up() {
    let iiwa = loaded(IIWA.urdf, &LoadOptions::default()).model;
    let ee = iiwa.ndof() - 1;
    assert_eq!(derive::base_joints(&iiwa, ee), 0);
    // Planar: a yaw joint between the platform and the arm's mount.
    let text =
        std::fs::read_to_string(common::repo().join("assets/urdf/mobile_smart_six.urdf")).unwrap();
    let planar = text.replacen(
        r#"<joint name="arm_mount" type="fixed">"#,
        r#"<joint name="base_yaw" type="continuous">
        <parent link="platform"/><child link="turntable"/><axis xyz="0 0 1"/>
        <limit effort="3000" velocity="3.0"/></joint>
      <link name="turntable"><inertial><mass value="5"/>
        <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
      <joint name="arm_mount" type="fixed">"#,
        1,
    );
    let planar = planar.replacen(
        r#"<parent link="platform"/><child link="arm_base"/>"#,
        r#"<parent link="turntable"/><child link="arm_base"/>"#,
        1,
    );
    let dir = common::out_dir("planar_base");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("planar.urdf"), &planar).unwrap();
    let text = "name = \"planar\"\nduration_s = 2.0\n[team]\nurdf = \"planar.urdf\"\n\
         [team.formation]\nstandoff_m = 1.2\n";
    std::fs::write(dir.join("scene.toml"), text).unwrap();
    let scene = Scene::load(&dir.join("scene.toml"), &[]).unwrap();
    let robot = comanip::setup::robot::robots(&scene).unwrap().remove(0);
    assert_eq!(robot.model.ndof(), 9);
    assert_eq!(robot.base_joints, 2, "x and y; the yaw turns with the arm");
    let (s, _) = common::run_scene(scene, "planar_base_run");
    println!(
        "planar: {}, max grasp separation {:.2e} m",
        s.status, s.max_grasp_separation_m
    );
    assert_eq!(s.status, "completed");
    assert!(s.max_grasp_separation_m < 1e-5);
    // A gantry: x, y (horizontal) and z prismatic joints, nothing revolving: all three reach.
    let travel =
        |lo: f64, hi: f64| format!(r#"lower="{lo}" upper="{hi}" effort="500" velocity="1""#);
    let gantry = format!(
        r#"<robot name="gantry"><link name="base"/>{}{}{}{}{}{}</robot>"#,
        joint(
            "x",
            "prismatic",
            "base",
            "a",
            "1 0 0",
            &travel(-2.0, 2.0),
            ""
        ),
        link("a", 20.0, 1.0, "0 0 0"),
        joint("y", "prismatic", "a", "b", "0 1 0", &travel(-2.0, 2.0), ""),
        link("b", 10.0, 1.0, "0 0 0"),
        joint("z", "prismatic", "b", "c", "0 0 1", &travel(0.0, 1.5), ""),
        link("c", 5.0, 1.0, "0 0 0"),
    );
    let g = Model::from_urdf_str(&gantry, "gantry").unwrap();
    assert_eq!(derive::base_joints(&g, 2), 0);
    let r = derive::reach(&g, 2, &Iso3::identity(), &[0.0, 0.0, 0.75]);
    let reach = r.reach_m;
    println!("gantry: shoulder {:?}, reach {reach}", r.shoulder);
    // x's travel 2 + y's 2 + z's 1.5 (each joint from the first on).
    assert!((reach - 5.5).abs() < 1e-12);
}

/// Item 6: each gallery scene (third-party arms, fixed-base and mobile, and a mixed team) runs
/// the paper's scheme
/// for 6 s and meets issue 10's final figures (h_int ≤ 2 N, tracking ≤ 5 mm and ≤ 2 mm in z,
/// velocity ≤ 0.02 m/s, ĥ_h ≤ 1.5 N) with t_c found; its figures are docs/robots.md's
/// `gallery` block.
#[test]
fn the_gallery_scenes_converge() {
    use common::figures::sig3;
    let scenes = ["iiwa", "panda", "xarm6_mobile", "mixed"];
    let limits: [(&str, f64); 5] = [
        ("internal_wrench_error_final_N", 2.0),
        ("tracking_error_pos_final_m", 0.005),
        ("tracking_error_z_final_m", 0.002),
        ("tracking_error_vel_final_mps", 0.02),
        ("human_wrench_est_error_final_N", 1.5),
    ];
    let summaries: Vec<serde_json::Value> = std::thread::scope(|scope| {
        let handles: Vec<_> = scenes
            .iter()
            .map(|name| {
                scope.spawn(move || {
                    let path = common::repo().join(format!("scenes/{name}.toml"));
                    let scene = Scene::load(&path, &["duration_s=6".into()]).expect("loads");
                    let (s, _) = common::run_scene(scene, &format!("gallery_{name}"));
                    serde_json::to_value(&s).unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut md = String::from(
        "| scene | robots | h_int final [N] | tracking final [mm] | ĥ_h final [N] | t_c [s] |\n|---|---|---|---|---|---|\n",
    );
    let mut failures = vec![];
    for (name, s) in scenes.iter().zip(&summaries) {
        assert_eq!(s["status"], "completed", "{name}");
        for (key, limit) in limits {
            let v = s[key].as_f64().unwrap_or(f64::INFINITY);
            if v > limit {
                failures.push(format!("{name}: {key} = {v} > {limit}"));
            }
        }
        let t_c = s["t_confidence_s"].as_f64();
        if t_c.is_none() {
            failures.push(format!("{name}: no t_c"));
        }
        let get = |k: &str| s[k].as_f64();
        md.push_str(&format!(
            "| `scenes/{name}.toml` | 3 | {} | {} | {} | {} |\n",
            sig3(get("internal_wrench_error_final_N")),
            sig3(get("tracking_error_pos_final_m").map(|v| v * 1e3)),
            sig3(get("human_wrench_est_error_final_N")),
            sig3(t_c),
        ));
    }
    md.push_str("| limit | | 2 | 5 | 1.5 | |\n");
    println!("{md}");
    assert!(failures.is_empty(), "{failures:#?}");
    common::figures::publish(
        "docs/robots.md",
        "gallery",
        "--test robots the_gallery_scenes_converge",
        &md,
    );
}

/// Item 5: a mixed team. `scenes/mixed.toml` gives each robot its own URDF and tool link (an
/// iiwa, a Panda, an xArm6): each robot's model, tool and derived values are its own, its
/// agent's belief (model, regressor's size, seeded model errors) is built from its own URDF,
/// and `[[team.robots]]` is refused when it does not have one entry per robot or names a
/// link its URDF lacks. Its 10 s run against issue 10's final figures, the force figures
/// scaled by the object's mass (1 kg against the paper's 5 kg): printed, with the tracking
/// figures scaled by the circle's radius (0.1 m against 1.5 m) beside them.
#[test]
fn a_mixed_team_gives_each_robot_its_own_model() {
    let path = common::repo().join("scenes/mixed.toml");
    let scene = Scene::load(&path, &[]).unwrap();
    let robots = comanip::setup::robot::robots(&scene).unwrap();
    let names: Vec<&str> = robots.iter().map(|r| r.model.name.as_str()).collect();
    assert_eq!(names, ["lbr_iiwa", "panda", "xarm6"]);
    let sizes: Vec<usize> = robots.iter().map(|r| r.model.ndof()).collect();
    assert_eq!(sizes, [7, 7, 6]);
    for r in &robots {
        assert_eq!(r.hold.kp.len(), r.model.ndof());
        assert_eq!(r.ik_seed().len(), r.model.ndof());
    }
    // Each agent's belief is its own robot's, with its own seeded dynamics estimate.
    for (k, r) in robots.iter().enumerate() {
        let (_, belief) = comanip::setup::agent_of(&scene, comanip::team::RobotId(k)).unwrap();
        assert_eq!(belief.model.name, r.model.name);
        assert_eq!(belief.q_initial.len(), r.model.ndof());
        let m_true = r.model.total_mass();
        let m_est = belief.dynamics_estimate.total_mass();
        println!(
            "robot {}: {} ({} joints), mass {m_true:.3} kg, believed {m_est:.3} kg",
            k + 1,
            r.model.name,
            r.model.ndof()
        );
        assert!(m_est != m_true && (m_est / m_true - 1.0).abs() <= 0.05 + 1e-12);
    }
    // Refusals naming the entry.
    let e = Scene::load(&path, &["team.n=4".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`team.robots`") && e.contains("one [[team.robots]] entry per robot"),
        "{e}"
    );
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace(
            "../assets",
            &common::repo().join("assets").display().to_string(),
        )
        .replace("\"panda_grasptarget\"", "\"hand\"");
    let e = comanip::setup::check(&scene_file("mixed_bad_tool", &text, &[]).unwrap())
        .unwrap_err()
        .to_string();
    println!("{e}");
    assert!(
        e.contains("`team.robots[1].tool_frame`") && e.contains("\"hand\""),
        "{e}"
    );
    // The run: issue 10's figures, forces scaled by the mass and lengths by the circle's
    // radius (the scene's 0.1 m against the paper's 1.5 m), with κ, k_p and d₀ derived.
    let (s, _) = common::run_scene(scene, "mixed_run");
    assert_eq!(s.status, "completed");
    let mass = 1.0 / 5.0;
    let radius = 0.1 / 1.5;
    let v = serde_json::to_value(&s).unwrap();
    let get = |k: &str| v[k].as_f64().unwrap_or(f64::INFINITY);
    let limits = [
        ("internal_wrench_error_final_N", 2.0 * mass),
        ("internal_wrench_error_p50_N", 5.0 * mass),
        ("human_wrench_est_error_final_N", 1.5 * mass),
        ("human_wrench_est_error_p90_N", 3.0 * mass),
        ("human_wrench_est_error_max_N", 100.0 * mass),
        ("tracking_error_pos_final_m", 0.005 * radius),
        ("tracking_error_pos_rms_m", 0.015 * radius),
        ("tracking_error_vel_final_mps", 0.02 * radius),
        ("tracking_error_z_final_m", 0.002 * radius),
    ];
    for (k, limit) in limits {
        println!("{k}: {:.3e} (issue 10's, scaled: {limit:.3e})", get(k));
    }
    for (k, limit) in limits {
        assert!(get(k) <= limit, "{k} = {} > {limit}", get(k));
    }
    assert!(s.t_confidence_s.is_some());
}

/// The loop inertias of `derive::loop_inertias` by a second algorithm. The task inertia
/// Λ + M_o/N is the kinetic energy of the cheapest motion that gives Σ_h a twist v: the robot's
/// joint velocity from the KKT system [M Jᵀ; J 0] [q̇; −λ] = [0; v] (½ q̇ᵀMq̇ = ½ vᵀΛv), plus the
/// object share's energy from its mass, centre and inertia. The null-space inertia is the
/// smallest eigenvalue of ZᵀMZ over an orthonormal basis Z of J's null space (from the SVD).
#[test]
fn loop_inertias_match_a_second_algorithm() {
    use nalgebra::{DMatrix, DVector, Matrix3};
    let opts = LoadOptions::default();
    let model = loaded(IIWA.urdf, &opts).model;
    let tool = model.frame_id(IIWA.tool).unwrap();
    let ee = model.frames[tool].body.unwrap();
    let q: Vec<f64> = derive::ik_seed(&model)
        .iter()
        .enumerate()
        .map(|(k, s)| s + 0.3 * ((k as f64) * 1.3).sin())
        .collect();
    let x_wr = Iso3::translation(0.4, -0.2, 0.0);
    let x_eh = Iso3::translation(0.02, 0.05, 0.1);
    let (m_o, c_h) = (1.5, Vec3::new(0.05, 0.02, -0.03));
    let i_c = Matrix3::new(0.04, 0.001, 0.0, 0.001, 0.05, 0.002, 0.0, 0.002, 0.03);
    let n_robots = 3;
    let share = derive::object_share(m_o, &c_h, &i_c, n_robots);
    let l = derive::loop_inertias(&model, &x_wr, &q, ee, &x_eh, &share).unwrap();
    let n = model.ndof();
    let m = comanip::model::dynamics::crba(&model, &x_wr, &q);
    let j =
        comanip::model::kinematics::frame_state(&model, &x_wr, &q, &vec![0.0; n], Some(ee), &x_eh)
            .jacobian;
    let mut kkt = DMatrix::zeros(n + 6, n + 6);
    kkt.view_mut((0, 0), (n, n)).copy_from(&m);
    kkt.view_mut((0, n), (n, 6)).copy_from(&j.transpose());
    kkt.view_mut((n, 0), (6, n)).copy_from(&j);
    let lu = kkt.lu();
    let mut worst: f64 = 0.0;
    for k in 0..6 {
        let v = comanip::math::Vec6::from_fn(|r, _| ((r * 7 + k * 3) as f64 * 0.9).cos());
        let mut rhs = DVector::zeros(n + 6);
        rhs.rows_mut(n, 6).copy_from(&v);
        let qd = lu.solve(&rhs).unwrap().rows(0, n).into_owned();
        let robot = 0.5 * (qd.transpose() * &m * &qd)[(0, 0)];
        let (lin, ang) = (v.fixed_rows::<3>(0), v.fixed_rows::<3>(3));
        let v_com = lin + ang.cross(&c_h);
        let object = 0.5 * (m_o * v_com.norm_squared() + (ang.transpose() * i_c * ang)[(0, 0)]);
        let want = robot + object / n_robots as f64;
        let got = 0.5 * (v.transpose() * l.task * v)[(0, 0)];
        println!("twist {k}: ½vᵀ(Λ + M_o/N)v = {got:.9}, KKT + object = {want:.9}");
        worst = worst.max((got - want).abs() / want);
    }
    assert!(
        worst < 1e-9,
        "relative difference {worst:.2e} (tolerance 1e-9)"
    );
    // J's null space: the eigenvectors of JᵀJ past its rank (6), the smallest eigenvalues.
    let eig = (j.transpose() * &j).symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let z = DMatrix::from_columns(
        &order[..n - 6]
            .iter()
            .map(|&c| eig.eigenvectors.column(c).into_owned())
            .collect::<Vec<_>>(),
    );
    let null = (z.transpose() * &m * &z).symmetric_eigenvalues().min();
    println!(
        "null-space inertia: {:.9} (λ_min(ZᵀMZ) = {null:.9})",
        l.null
    );
    assert!((l.null - null).abs() < 1e-9 * null);
}

/// The κ bound is the discrete-time stability of the team's velocity feedback on its closed
/// chain: on three mobile xArm6 the paper's κ = 800 gives a per-tick gain a = dt·N·(K_s + κ)/m
/// past 2 (`comanip check` warns), and the law's velocity error s then grows |1 − a| times a
/// tick, as v⁺ = (1 − a)v does, until the torques saturate. The derived κ (a = 0.5) keeps it
/// small, and its run converges (`the_gallery_scenes_converge`).
#[test]
fn the_papers_kappa_diverges_on_light_arms_as_the_discrete_loop_predicts() {
    let path = common::repo().join("scenes/xarm6_mobile.toml");
    let paper = ["gains.kappa=800".to_owned(), "duration_s=0.1".to_owned()];
    let scene = Scene::load(&path, &paper).unwrap();
    let report = comanip::setup::check(&scene).unwrap();
    let note = report
        .lines()
        .find(|l| l.starts_with("gains: gains.kappa"))
        .unwrap();
    println!("{note}");
    let a: f64 = note
        .split("velocity by ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap();
    assert!(a > 2.0, "a = {a}");
    // The three robots' s at a tick (18 values).
    let s_at = |metrics: &common::Metrics, tick: usize| -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(
            18,
            (1..=3).flat_map(|r| {
                ["fx", "fy", "fz", "mx", "my", "mz"]
                    .map(|c| metrics.column(&format!("plots/robot_{r}/law/s/{c}"))[tick])
            }),
        )
    };
    let s_norm = |metrics: &common::Metrics, tick: usize| s_at(metrics, tick).norm();
    // How much s changes in a tick against its size, at worst over ticks 10–99: a loop that
    // rings flips s every tick (about 2), a smooth one changes it by a little.
    let roughness = |metrics: &common::Metrics| {
        (10..99)
            .map(|t| (s_at(metrics, t + 1) - s_at(metrics, t)).norm() / s_norm(metrics, t))
            .fold(0.0, f64::max)
    };
    let (_, letter) = common::run_scene(scene, "xarm6_kappa_800");
    // Ticks 3 to 7: past the first ticks' start-up, before the torques saturate.
    let growth = (s_norm(&letter, 7) / s_norm(&letter, 3)).powf(0.25);
    println!(
        "‖s‖ grows {growth:.3} times a tick (|1 − a| = {:.3})",
        a - 1.0
    );
    assert!((growth / (a - 1.0) - 1.0).abs() < 0.15);
    let derived = Scene::load(&path, &["duration_s=0.1".to_owned()]).unwrap();
    let (_, ok) = common::run_scene(derived, "xarm6_kappa_derived");
    let (rough_letter, rough_derived) = (roughness(&letter), roughness(&ok));
    println!(
        "largest change of s in a tick, against ‖s‖ (ticks 10–99): κ = 800 {rough_letter:.3}, \
         derived {rough_derived:.3}"
    );
    assert!(rough_letter > 1.0 && rough_derived < 0.2);
}
