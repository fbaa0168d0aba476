//! What a robot of the scene is: its model (the URDF as `team.inertia` and
//! `team.locked_joints` read it), its tool, and each per-robot value the scene gives or, where
//! it leaves one unset, the robot's own: the built-in robot's tuned values, or for any other
//! URDF values derived from it ([`crate::model::derive`]). A value the scene gives wins and is
//! checked against the URDF, naming the key.

use std::path::PathBuf;

use crate::control::hold::HoldGains;
use crate::math::Iso3;
use crate::model::{LoadOptions, Model, derive};
use crate::scene::{BUILTIN_URDF, BUILTIN_URDF_NAME, Scene, SceneError, builtin};

/// One robot, resolved.
#[derive(Clone, Debug)]
pub struct RobotSpec {
    pub model: Model,
    /// The body carrying the grasp frame, and the grasp frame in it (X_EG).
    pub ee_body: usize,
    pub x_eg: Iso3,
    /// How many joints at the head of the tool's chain are the mobile base (IK leaves them).
    pub base_joints: usize,
    /// Where the IK starts, one value per joint each [m, rad]: the seed first, and when it is
    /// derived its perturbations ([`derive::ik_seeds`]); placement keeps the most dexterous
    /// solution.
    pub ik_starts: Vec<Vec<f64>>,
    pub hold: HoldGains,
    /// Horizontal distance from the grasp point to the root [m].
    pub standoff_m: f64,
    /// The arm's reach from its shoulder, the shoulder joint, and its origin in the root frame
    /// at the seed [m] ([`derive::reach`]).
    pub reach_m: f64,
    pub shoulder_joint: usize,
    pub shoulder: crate::math::Vec3,
    /// The keys the robot's own values filled, and what the loader changed or could not use
    /// (`comanip check` and the run print them).
    pub derived: Vec<&'static str>,
    pub notes: Vec<String>,
    /// The adaptive law's κ and null-space damping d₀ for this robot: the scene's, or derived
    /// at the initial grasp from the team's and the robot's loop inertias
    /// ([`derive::loop_inertias`]; set after placement, `setup::loop_gains`).
    pub kappa: f64,
    pub null_damping: f64,
    /// The adaptive law's tracking gain k_p: the scene's, or derived from κ and the team.
    pub k_p: f64,
    /// The URDF's name in messages (its path, or the built-in's name).
    pub source: String,
}

/// The environment's `ROS_PACKAGE_PATH`, the folders `package://` meshes are looked up in.
fn ros_package_path() -> Vec<PathBuf> {
    std::env::var_os("ROS_PACKAGE_PATH")
        .map(|v| std::env::split_paths(&v).collect())
        .unwrap_or_default()
}

/// Every robot of a scene, resolved in team order: `team.*`, with each `[[team.robots]]`
/// entry's own keys over them. A URDF named by several robots is read once.
pub fn robots(scene: &Scene) -> Result<Vec<RobotSpec>, SceneError> {
    let mut loaded: Vec<(String, crate::model::Loaded)> = vec![];
    (0..scene.team.n)
        .map(|k| robot(scene, k, &mut loaded))
        .collect()
}

/// Robot `k` of the scene, resolved; fails naming the key (`team.robots[k].…` for a key of
/// its own entry). `cache` holds the URDFs read so far, by name.
fn robot(
    scene: &Scene,
    k: usize,
    cache: &mut Vec<(String, crate::model::Loaded)>,
) -> Result<RobotSpec, SceneError> {
    let fail = |key: &str, msg: String| SceneError::new(&scene.source, key, msg);
    let team = &scene.team;
    let entry = team.robots.get(k).cloned().unwrap_or_default();
    // A key's value and name: the entry's own, else the team's.
    let own = |field: &str| format!("team.robots[{k}].{field}");
    let (urdf, urdf_key) = match &entry.urdf {
        Some(u) => (u.clone(), own("urdf")),
        None => (team.urdf.clone(), "team.urdf".to_owned()),
    };
    let options = LoadOptions {
        inertia: team.inertia,
        locked_joints: team.locked_joints.clone(),
        package_path: ros_package_path(),
    };
    let builtin = urdf.is_empty();
    let loaded = match cache.iter().find(|(name, _)| *name == urdf) {
        Some((_, l)) => l.clone(),
        None => {
            let l = if builtin {
                Model::load_urdf_str(BUILTIN_URDF, BUILTIN_URDF_NAME, None, &options)
            } else {
                Model::load_urdf_file(&scene.base_dir.join(&urdf), &options)
            }
            .map_err(|e| match e {
                crate::model::ModelError::Lock { .. } => fail("team.locked_joints", e.to_string()),
                _ => fail(&urdf_key, e.to_string()),
            })?;
            cache.push((urdf.clone(), l.clone()));
            l
        }
    };
    let model = loaded.model;
    let (tool, tool_key) = match &entry.tool_frame {
        Some(t) => (t.clone(), own("tool_frame")),
        None => (team.tool_frame.clone(), "team.tool_frame".to_owned()),
    };
    let (ee_body, x_eg) = tool_frame(scene, &model, &tool, &tool_key)?;
    let mut derived = vec![];
    let n = model.ndof();
    let joints = || {
        model
            .joints
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
    };
    let sized = |key: &str, v: &[f64]| {
        if v.len() == n {
            Ok(())
        } else {
            Err(fail(
                key,
                format!(
                    "expected {n} values (one per joint of the URDF: {:?}), found {}",
                    joints(),
                    v.len()
                ),
            ))
        }
    };
    let given_seed = match &entry.ik_seed {
        Some(seed) => Some((seed.clone(), own("ik_seed"))),
        None if !team.ik_seed.is_empty() => Some((team.ik_seed.clone(), "team.ik_seed".into())),
        None => None,
    };
    let ik_starts = match given_seed {
        Some((seed, key)) => {
            sized(&key, &seed)?;
            vec![seed]
        }
        None => {
            derived.push("team.ik_seed");
            if builtin {
                vec![builtin::IK_SEED.to_vec()]
            } else {
                derive::ik_seeds(&model)
            }
        }
    };
    let ik_seed = &ik_starts[0];
    let hold_given = &scene.gains.hold;
    let (kp, kd) = if builtin {
        (builtin::HOLD_KP.to_vec(), builtin::HOLD_KD.to_vec())
    } else {
        derive::hold_gains(&model, ik_seed, scene.physics.dt_s)
    };
    let mut hold = HoldGains { kp, kd };
    for (key, given, value) in [
        ("gains.hold.kp", &hold_given.kp, &mut hold.kp),
        ("gains.hold.kd", &hold_given.kd, &mut hold.kd),
    ] {
        if given.is_empty() {
            derived.push(key);
        } else {
            sized(key, given)?;
            *value = given.clone();
        }
    }
    let derive::Reach {
        shoulder_joint,
        shoulder,
        reach_m,
    } = derive::reach(&model, ee_body, &x_eg, ik_seed);
    let standoff_m = match entry.standoff_m.or(team.formation.standoff_m) {
        Some(s) => s,
        None => {
            derived.push("team.formation.standoff_m");
            if builtin {
                builtin::STANDOFF_M
            } else {
                let grasp_z = scene.object.position_m[2];
                derive::standoff(&shoulder, reach_m, grasp_z)
            }
        }
    };
    Ok(RobotSpec {
        base_joints: derive::base_joints(&model, ee_body),
        model,
        ee_body,
        x_eg,
        ik_starts,
        hold,
        standoff_m,
        reach_m,
        shoulder_joint,
        shoulder,
        derived,
        kappa: derive::KAPPA_CAP,
        null_damping: derive::NULL_DAMPING_CAP,
        k_p: derive::K_P_TABLE2,
        notes: loaded.notes,
        source: if builtin {
            BUILTIN_URDF_NAME.to_owned()
        } else {
            urdf
        },
    })
}

/// The robot's tool (link `name`, given by `key`): the body that carries the grasp frame, and
/// the grasp frame in it.
fn tool_frame(
    scene: &Scene,
    model: &Model,
    name: &str,
    key: &str,
) -> Result<(usize, Iso3), SceneError> {
    let file = &scene.source;
    let tool = model.frame_id(name).ok_or_else(|| {
        SceneError::new(
            file,
            key,
            format!(
                "the URDF has no link named {name:?}; links: {:?}",
                model
                    .frames
                    .iter()
                    .map(|f| f.name.as_str())
                    .collect::<Vec<_>>()
            ),
        )
    })?;
    let Some(ee_body) = model.frames[tool].body else {
        return Err(SceneError::new(
            file,
            key,
            "the tool frame does not move with any joint",
        ));
    };
    Ok((ee_body, model.frames[tool].x_bf))
}

impl RobotSpec {
    /// The IK seed (the first start) [m, rad].
    pub fn ik_seed(&self) -> &[f64] {
        &self.ik_starts[0]
    }

    /// What `comanip check` says of the robot: its joints, what the loader changed, and each
    /// value the robot filled.
    pub fn report(&self) -> String {
        let mut out = format!(
            "robot: {} ({} joints: {}), tool on `{}`, base joints {}, reach {:.3} m from `{}`\n",
            self.model.name,
            self.model.ndof(),
            self.model
                .joints
                .iter()
                .map(|j| j.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            self.model.bodies[self.ee_body].name,
            self.base_joints,
            self.reach_m,
            self.model.joints[self.shoulder_joint].name,
        );
        for note in &self.notes {
            out.push_str(&format!("  urdf: {note}\n"));
        }
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        for key in &self.derived {
            let value = match *key {
                "team.ik_seed" => format!("[{}]", fmt(self.ik_seed())),
                "gains.hold.kp" => format!("[{}]", fmt(&self.hold.kp)),
                "gains.hold.kd" => format!("[{}]", fmt(&self.hold.kd)),
                "team.formation.standoff_m" => format!("{:.4}", self.standoff_m),
                "gains.kappa" => format!("{:.1}", self.kappa),
                "gains.null_damping" => format!("{:.2}", self.null_damping),
                "gains.k_p" => format!("{:.3}", self.k_p),
                _ => String::new(),
            };
            out.push_str(&format!("  from the robot: {key} = {value}\n"));
        }
        out
    }
}
