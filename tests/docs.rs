//! The scene and outputs references (`docs/scene.md`, `docs/outputs.md`) are generated from
//! the doc comments of the schema (`src/scene/mod.rs`, `src/model/human.rs`), the summary (`src/sim/summary.rs`,
//! `src/sim/compare.rs`) and the signal names (`src/record/names.rs`), with the defaults
//! from `Scene::default()`: this test regenerates them and fails when the committed files
//! differ, so they cannot drift. `COMANIP_BLESS=1 cargo test --release --test docs` rewrites
//! them.

mod common;

use std::collections::BTreeMap;

use comanip::scene::{
    Coriolis, Engine, ExternalShare, Feedforward, FollowerObserver, FormationKind, JointSweeps,
    LeaderLayer, LowLevelLaw, Scene, Topology, TrajectoryKind,
};

/// A struct's fields: (name, Rust type, doc text), in order.
type Fields = Vec<(String, String, String)>;

/// Every `pub struct Name { … }` of a source file with its fields' doc comments.
fn structs(source: &str) -> BTreeMap<String, Fields> {
    let mut out = BTreeMap::new();
    let mut current: Option<(String, Fields)> = None;
    let mut doc: Vec<String> = vec![];
    let mut skip = false;
    let mut flatten = false;
    for line in source.lines() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("pub struct ")
            && let Some(name) = rest.strip_suffix(" {")
        {
            current = Some((name.to_owned(), vec![]));
            doc.clear();
            continue;
        }
        let Some((name, fields)) = current.as_mut() else {
            continue;
        };
        if t == "}" {
            out.insert(name.clone(), std::mem::take(fields));
            current = None;
        } else if let Some(d) = t.strip_prefix("///") {
            doc.push(d.trim().to_owned());
        } else if let Some(f) = t.strip_prefix("pub ") {
            let (field, ty) = f.split_once(": ").expect("a field");
            let ty = ty.trim_end_matches(',');
            // A flattened block's keys sit in this table: marked, expanded by `keys`.
            let ty = if std::mem::take(&mut flatten) {
                format!("{FLATTEN}{ty}")
            } else {
                ty.to_owned()
            };
            if !std::mem::take(&mut skip) {
                fields.push((field.to_owned(), ty, doc.join(" ")));
            }
            doc.clear();
        } else if t.starts_with("#[") {
            // `#[serde(skip)]`: not a key of the file or of the summary.
            skip |= t.contains("serde(skip)");
            flatten |= t.contains("serde(flatten)");
        } else {
            doc.clear();
        }
    }
    out
}

/// The type prefix of a `#[serde(flatten)]` field in [`structs`].
const FLATTEN: &str = "flatten ";

/// A table's keys: its fields, each flattened block's fields in its place.
fn keys(all: &BTreeMap<String, Fields>, ty: &str) -> Fields {
    let mut out = vec![];
    for f in &all[ty] {
        match f.1.strip_prefix(FLATTEN) {
            Some(block) => out.extend(keys(all, block)),
            None => out.push(f.clone()),
        }
    }
    out
}

fn words(all: &[impl std::fmt::Display]) -> String {
    let w: Vec<String> = all.iter().map(|x| format!("\"{x}\"")).collect();
    format!("one of {}", w.join(", "))
}

/// A Rust field type as a scene value.
fn value_kind(ty: &str) -> String {
    match ty {
        "f64" => "number".into(),
        "usize" | "u64" => "integer".into(),
        "bool" => "bool".into(),
        "String" => "string".into(),
        "Option<f64>" => "number (optional)".into(),
        "Vec<f64>" => "array of numbers".into(),
        "Vec<[f64; 3]>" => "array of [x, y, z]".into(),
        "Vec<[usize; 2]>" => "array of [a, b]".into(),
        "AxisSchedules" => "keyframes per axis: `x`, `y`, `z` = [[t_s, value], …]".into(),
        "Engine" => words(Engine::ALL),
        "Coriolis" => words(Coriolis::ALL),
        "JointSweeps" => words(JointSweeps::ALL),
        "RelayCarry" => words(comanip::control::trajectory_observer::RelayCarry::ALL),
        "HumanWrenchSum" => words(comanip::control::network::HumanWrenchSum::ALL),
        "LowLevelLaw" => words(LowLevelLaw::ALL),
        "LeaderLayer" => words(LeaderLayer::ALL),
        "Topology" => words(Topology::ALL),
        "FormationKind" => words(FormationKind::ALL),
        "TrajectoryKind" => words(TrajectoryKind::ALL),
        "Feedforward" => words(Feedforward::ALL),
        "ExternalShare" => words(ExternalShare::ALL),
        "FollowerObserver" => words(FollowerObserver::ALL),
        "InertiaPolicy" => words(comanip::model::InertiaPolicy::ALL),
        "Vec<String>" => "array of strings".into(),
        "Vec<RobotEntry>" => "array of tables `[[team.robots]]`".into(),
        "Option<String>" => "string (optional)".into(),
        "Option<Vec<f64>>" => "array of numbers (optional)".into(),
        "std::collections::BTreeMap<String, toml::Table>" => "tables `[laws.<name>]`".into(),
        t if t.starts_with("[f64; ") => format!("array of {} numbers", &t[6..t.len() - 1]),
        t => panic!("no scene kind for the Rust type {t} (add it to value_kind)"),
    }
}

fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

/// The files whose structs make up the scene schema.
const SCHEMA_FILES: [&str; 8] = [
    "src/scene/mod.rs",
    "src/model/human.rs",
    "src/control/shared_control.rs",
    "src/control/wrench_observer.rs",
    "src/control/trajectory_observer.rs",
    "src/control/adaptive.rs",
    "src/control/hold.rs",
    "src/control/reference.rs",
];

/// The scene reference, from the schema's doc comments and the defaults.
fn scene_reference() -> (String, usize) {
    // The schema: `src/scene/mod.rs`, the human's table, which lives with its model, and each
    // controller's own parameter block, which lives with the controller.
    let mut all = BTreeMap::new();
    for file in SCHEMA_FILES {
        let source = std::fs::read_to_string(common::repo().join(file)).unwrap();
        all.extend(structs(&source));
    }
    let defaults = toml::Value::try_from(Scene::default()).unwrap();
    let tables: [(&str, &str); 12] = [
        ("", "Scene"),
        ("team", "Team"),
        ("team.formation", "Formation"),
        ("team.robots[k]", "RobotEntry"),
        ("object", "Object"),
        ("human", "Human"),
        ("graph", "GraphSpec"),
        ("gains", "Gains"),
        ("gains.hold", "HoldGains"),
        ("physics", "Physics"),
        ("trajectory", "TrajectorySpec"),
        ("record", "RecordSpec"),
    ];
    let table_types: Vec<&str> = tables.iter().map(|t| t.1).collect();
    let mut md = String::from(
        "# Scene reference\n\n\
         Generated from the doc comments of `src/scene/mod.rs` (`src/model/human.rs` for\n\
         `[human]`, and each controller's module for its block of `[gains]` and for\n\
         `[trajectory]`) and the defaults of `Scene::default()` by `tests/docs.rs`\n\
         (`COMANIP_BLESS=1 cargo test --release --test docs` rewrites it; the test fails when\n\
         it drifts). Every key has a default: the paper's\n\
         Table 2 and Section 5, with the `hold` law, so an empty file is the paper's setup held\n\
         still. Unknown keys, wrong types and inconsistent values are refused before anything\n\
         runs, naming the file, the key and what was expected. `--set key=value` overrides any\n\
         key (a TOML value; a bare word is a string).\n",
    );
    let mut rows = 0;
    for (path, ty) in tables {
        let fields = &keys(&all, ty);
        md.push_str(&format!(
            "\n## {}\n\n| key | value | default | meaning |\n|---|---|---|---|\n",
            if path.is_empty() {
                "top level".to_owned()
            } else if let Some(array) = path.strip_suffix("[k]") {
                format!("`[[{array}]]`, one per robot")
            } else {
                format!("`[{path}]`")
            }
        ));
        // A field without its own doc shares the one of the field before it (a group).
        let mut last = String::new();
        for (field, fty, doc) in fields {
            let doc = if doc.is_empty() {
                last.clone()
            } else {
                doc.clone()
            };
            last = doc.clone();
            if table_types.contains(&fty.as_str()) {
                continue; // its own table below
            }
            let key = if path.is_empty() {
                field.clone()
            } else {
                format!("{path}.{field}")
            };
            let mut v = &defaults;
            for part in key.split('.') {
                v = v.get(part).unwrap_or(&toml::Value::Boolean(false));
            }
            let default = if fty.starts_with("Option<") {
                "unset".to_owned()
            } else if fty == "AxisSchedules" {
                let axes: Vec<String> = ["x", "y", "z"]
                    .iter()
                    .map(|a| {
                        format!(
                            "{a} = {}",
                            v.get(a).map(|x| x.to_string()).unwrap_or_default()
                        )
                    })
                    .collect();
                axes.join(", ")
            } else {
                v.to_string()
            };
            assert!(
                !doc.trim().is_empty(),
                "{key} has no doc comment to document it by"
            );
            md.push_str(&format!(
                "| `{key}` | {} | `{}` | {} |\n",
                cell(&value_kind(fty)),
                cell(&default),
                cell(&doc)
            ));
            rows += 1;
        }
    }
    (md, rows)
}

/// `summary.json`'s keys and the recorded signals, from their doc comments.
fn outputs_reference() -> (String, usize) {
    let repo = common::repo();
    let summary = structs(&std::fs::read_to_string(repo.join("src/sim/summary.rs")).unwrap());
    let compare = structs(&std::fs::read_to_string(repo.join("src/sim/compare.rs")).unwrap());
    let host = structs(&std::fs::read_to_string(repo.join("src/sim/host.rs")).unwrap());
    let mut md = String::from(
        "# Outputs reference\n\n\
         Generated from the doc comments of `src/sim/summary.rs`, `src/sim/compare.rs`,\n\
         `src/sim/host.rs` and\n\
         `src/record/names.rs` by `tests/docs.rs` (`COMANIP_BLESS=1 cargo test --release --test\n\
         docs` rewrites it; the test fails when it drifts).\n\n\
         A run writes into its folder (default `runs/<scene name>`):\n\n\
         - `run.rrd` — the Rerun recording (timeline `sim_time`): the scalar signals below every\n  \
           tick, and at `record.rate_3d_hz` the 3D entities `world/robot_i/<link>` (each link's\n  \
           pose), `world/robot_i/<link>/visual_k` (its shapes, static), `world/object`,\n  \
           `world/forces/grasp` (grasp forces, 0.01 m/N), `world/forces/human`,\n  \
           `world/human/hand`, and `state/robot_i/joint_positions` (q, f64); the file carries its\n  \
           own layout (`src/record/blueprint.rs`).\n\
         - `metrics.csv` — `time_s`, then one column per signal, named like its `.rrd` entity,\n  \
           one row per tick, each number in its shortest round-trip form.\n\
         - `summary.json` — the run's figures (below).\n\n\
         Units are in the names (`_m`, `_s`, `_N`, `_Nm`, `_mps`, `_rad`); mixed norms say so.\n\n\
         ## `summary.json`\n\n| key | meaning |\n|---|---|\n",
    );
    let mut rows = 0;
    let mut push = |md: &mut String, key: String, doc: &str| {
        assert!(
            !doc.trim().is_empty(),
            "{key} has no doc comment to document it by"
        );
        md.push_str(&format!("| `{key}` | {} |\n", cell(doc)));
        rows += 1;
    };
    // A field without its own doc shares the one of the field before it (grouped keys).
    let mut last = String::new();
    for (field, ty, doc) in &summary["Summary"] {
        let doc = if doc.is_empty() { &last } else { doc };
        match ty.as_str() {
            "PhaseTimes" => {
                for (f, _, d) in &summary["PhaseTimes"] {
                    push(
                        &mut md,
                        format!("{field}.{f}"),
                        &format!("Mean wall time per tick [µs]: {d}"),
                    );
                }
            }
            "Option<RealtimeStats>" => {
                push(
                    &mut md,
                    field.clone(),
                    "Null unless the run was `--realtime`; then:",
                );
                for (f, _, d) in &summary["RealtimeStats"] {
                    push(
                        &mut md,
                        format!("{field}.{f}"),
                        &format!("`--realtime` only: {d}"),
                    );
                }
            }
            "Option<Vec<crate::sim::host::TransportStats>>" => {
                push(
                    &mut md,
                    field.clone(),
                    &format!("{doc} Null in process; then one entry per robot:"),
                );
                let mut last = String::new();
                for (f, _, d) in &host["TransportStats"] {
                    let d = if d.is_empty() { &last } else { d };
                    push(&mut md, format!("{field}[].{f}"), d);
                    last = d.clone();
                }
            }
            "flatten Option<crate::sim::compare::CompareSummary>" => {
                for (f, _, d) in &compare["CompareSummary"] {
                    push(&mut md, f.clone(), &format!("`comanip compare` only: {d}"));
                }
            }
            _ => push(&mut md, field.clone(), doc),
        }
        last = doc.clone();
    }
    md.push_str(
        "\n## Signals (`metrics.csv` columns, `.rrd` scalars)\n\n| name | meaning |\n|---|---|\n",
    );
    let names = std::fs::read_to_string(repo.join("src/record/names.rs")).unwrap();
    let mut doc: Vec<String> = vec![];
    let mut shared = String::new();
    let mut in_robot = false;
    for line in names.lines() {
        let t = line.trim();
        if t.starts_with("pub mod per_robot") {
            in_robot = true;
            continue;
        }
        if let Some(d) = t.strip_prefix("///") {
            doc.push(d.trim().to_owned());
            continue;
        }
        if let Some(rest) = t.strip_prefix("pub const ")
            && let Some((_, value)) = rest.split_once("= \"")
        {
            let value = value.trim_end_matches("\";");
            if !doc.is_empty() {
                shared = doc.join(" ");
            }
            let name = if in_robot {
                format!("plots/robot_i/{value}")
            } else {
                value.to_owned()
            };
            push(&mut md, name, &shared);
        }
        doc.clear();
    }
    md.push_str(
        "\nVectors are `{name}/x, /y, /z`, wrenches `{name}/fx … /mz`, π_h's entries\n\
         `{name}/{d,k,kp}_{x,y,z}`; `plots/compare/robot_i/{force_error_N,moment_error_Nm,grasp_moment_error_Nm}` with\n\
         `comanip compare` only; the leader's and the adaptive law's signals only when they run.\n",
    );
    (md, rows)
}

fn check(file: &str, generated: &str) {
    let path = common::repo().join(file);
    if std::env::var("COMANIP_BLESS").is_ok() {
        std::fs::write(&path, generated).unwrap();
        println!("wrote {file}");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(committed.lines().count().min(generated.lines().count()));
        panic!(
            "{file} is out of date (first difference at line {}); regenerate it with \
             COMANIP_BLESS=1 cargo test --release --test docs",
            line + 1
        );
    }
}

#[test]
fn scene_reference_is_generated_from_the_schema() {
    let (md, rows) = scene_reference();
    // Every leaf key of the default scene has its row (a table key is its own section).
    let defaults = toml::Value::try_from(Scene::default()).unwrap();
    fn leaves(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t)
                if !["stiffness", "damping"].iter().any(|s| prefix.ends_with(s)) =>
            {
                for (k, x) in t {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(x, &p, out);
                }
            }
            _ => out.push(prefix.to_owned()),
        }
    }
    let mut keys = vec![];
    leaves(&defaults, "", &mut keys);
    for k in &keys {
        assert!(
            md.contains(&format!("| `{k}` |")),
            "{k} has no row in docs/scene.md"
        );
    }
    println!(
        "{rows} keys documented, {} leaf keys in the default scene",
        keys.len()
    );
    check("docs/scene.md", &md);
}

#[test]
fn outputs_reference_is_generated_from_the_summary_and_names() {
    let (md, rows) = outputs_reference();
    // Every key the summary writes has its row.
    let (s, _) = common::run_paper("docs_summary", &["duration_s=0.01", "record.metrics=false"]);
    let json = serde_json::to_value(&s).unwrap();
    for (k, v) in json.as_object().unwrap() {
        match v.as_object() {
            Some(inner) => {
                for f in inner.keys() {
                    assert!(
                        md.contains(&format!("| `{k}.{f}` |")),
                        "{k}.{f} undocumented"
                    );
                }
            }
            None => assert!(md.contains(&format!("| `{k}` |")), "{k} undocumented"),
        }
    }
    println!(
        "{rows} rows; {} summary keys checked",
        json.as_object().unwrap().len()
    );
    check("docs/outputs.md", &md);
}

/// The generated figure blocks' comparison: one unit in the last printed digit passes,
/// anything else fails; `sig3` prints three significant digits.
#[test]
fn figure_blocks_tolerate_a_last_digit_and_nothing_else() {
    use common::figures::{same_figures, sig3};
    let ok = [
        ("h_int 1.23 N, t_c 0.249 s", "h_int 1.24 N, t_c 0.248 s"),
        ("separation 1.93e-15 m.", "separation 1.94e-15 m."),
        ("| line | 12 | 4.2 |", "| line | 12 | 4.2 |"),
        ("robot_1: 850", "robot_1: 851"),
    ];
    for (a, b) in ok {
        assert_eq!(same_figures(a, b), Ok(()), "{a} ~ {b}");
    }
    let bad = [
        ("h_int 1.23 N", "h_int 1.25 N"),
        ("separation 1.9e-15 m", "separation 1.9e-14 m"),
        ("h_int 1.23 N", "h_int 1.23 mm"),
        ("1.23", "1.2"),
        ("a | b", "a | b | c"),
    ];
    for (a, b) in bad {
        assert!(same_figures(a, b).is_err(), "{a} vs {b} must differ");
    }
    let printed: Vec<String> = [1.2345, 0.045678, 123.45, 1234.5, 1.934e-15, 0.0]
        .iter()
        .map(|&v| sig3(Some(v)))
        .collect();
    assert_eq!(printed, ["1.23", "0.0457", "123", "1234", "1.93e-15", "0"]);
    assert_eq!(sig3(None), "–");
}
