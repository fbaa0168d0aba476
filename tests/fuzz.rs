//! A seeded, deterministic fuzz of the scene input (issue 11): mutants of the committed scenes —
//! values replaced by extreme, non-finite, wrong-typed or garbage ones, lines deleted or
//! duplicated — go through the same path as `comanip check` (parse, validate, build the
//! world); every one is either accepted or refused with a message naming a key, and none
//! panics. A sample of the accepted ones then runs for a few ticks: each ends `completed` or
//! `failed`, never panics, and its summary is finite where it claims completion.

mod common;

use comanip::scene::Scene;
use rand::{Rng, SeedableRng};

const REPLACEMENTS: [&str; 22] = [
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "1e-308",
    "2",
    "1000000000",
    "9223372036854775807",
    "\"text\"",
    "\"\"",
    "[]",
    "[1.0, 2.0]",
    "[[0.0, 1.0], [0.0, 2.0]]",
    "true",
    "{ a = 1 }",
    "0.5",
    "-0.0",
    "@@@",
    "[nan, nan, nan]",
];

fn mutate(text: &str, rng: &mut impl Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let candidates: Vec<usize> = (0..lines.len())
        .filter(|&k| lines[k].contains('=') && !lines[k].trim_start().starts_with('#'))
        .collect();
    for _ in 0..rng.random_range(1..=3) {
        let k = candidates[rng.random_range(0..candidates.len())];
        match rng.random_range(0..10) {
            0 => lines[k].clear(),
            1 => {
                let l = lines[k].clone();
                lines.insert(k, l);
            }
            2 => lines[k] = "@@ garbage ==".into(),
            _ => {
                let key = lines[k].split('=').next().unwrap_or("").to_owned();
                let v = REPLACEMENTS[rng.random_range(0..REPLACEMENTS.len())];
                lines[k] = format!("{key}= {v}");
            }
        }
    }
    lines.join("\n")
}

#[test]
fn mutated_scenes_are_accepted_or_refused_by_key_never_a_panic() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let scenes = ["scenes/paper.toml", "scenes/hold.toml"];
    let texts: Vec<String> = scenes
        .iter()
        .map(|s| std::fs::read_to_string(common::repo().join(s)).unwrap())
        .collect();
    let (mut accepted, mut refused) = (vec![], 0);
    for n in 0..1000 {
        let k = n % texts.len();
        let text = mutate(&texts[k], &mut rng);
        let outcome = std::panic::catch_unwind(|| {
            match Scene::from_toml_str(&text, scenes[k], "fuzz", common::repo(), &[]) {
                Err(e) => Err(e.to_string()),
                Ok(scene) => match comanip::setup::build(&scene) {
                    Err(e) => Err(e.to_string()),
                    Ok(_) => Ok(scene),
                },
            }
        });
        match outcome {
            Err(_) => panic!("mutant {n} panicked:\n{text}"),
            Ok(Err(e)) => {
                assert!(
                    e.starts_with(scenes[k]) && e.contains('`'),
                    "mutant {n}: a refusal that names no key: {e}"
                );
                refused += 1;
            }
            Ok(Ok(scene)) => accepted.push((n, scene)),
        }
    }
    println!(
        "1000 mutants: {} accepted, {refused} refused",
        accepted.len()
    );
    // A sample of the accepted ones for 20 ticks each.
    let mut ran = 0;
    for (n, mut scene) in accepted.into_iter().step_by(7).take(40) {
        scene.duration_s = 20.0 * scene.physics.dt_s;
        let dir = common::out_dir(&format!("fuzz_{n}"));
        let outputs = comanip::record::Outputs::new(&dir, false, true);
        let result = std::panic::catch_unwind(|| {
            comanip::run::run(&scene, &outputs, &comanip::run::RunOptions::default())
        });
        let summary = match result {
            Err(_) => panic!("accepted mutant {n} panicked in its run"),
            Ok(Err(e)) => panic!("accepted mutant {n}: run error {e}"),
            Ok(Ok(s)) => s,
        };
        assert!(
            summary.status == "completed" || summary.status == "failed",
            "mutant {n}: {}",
            summary.status
        );
        if summary.status == "completed" {
            let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
            assert!(
                !csv.contains("NaN") && !csv.contains("inf"),
                "mutant {n}: a non-finite cell in a completed run's metrics.csv"
            );
        }
        ran += 1;
    }
    println!("{ran} accepted mutants ran 20 ticks each without a panic");
}

/// URDF mutants (issue 11): attribute values of the built-in robot replaced by extreme,
/// non-finite or garbage ones go through the model loader and, when accepted, through a world
/// build of the paper's team with that robot: accepted or refused by link or joint, no panic.
#[test]
fn mutated_urdfs_are_accepted_or_refused_by_name_never_a_panic() {
    let urdf =
        std::fs::read_to_string(common::repo().join("assets/urdf/mobile_smart_six.urdf")).unwrap();
    // Every attribute value that is a number list: (start, end) byte ranges inside quotes.
    let mut ranges = vec![];
    let bytes = urdf.as_bytes();
    let mut k = 0;
    while let Some(q) = urdf[k..].find("=\"") {
        let start = k + q + 2;
        let Some(len) = urdf[start..].find('"') else {
            break;
        };
        let value = &urdf[start..start + len];
        if value
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || c == '-')
        {
            ranges.push((start, start + len));
        }
        k = start + len + 1;
    }
    assert!(bytes.len() > 1000 && ranges.len() > 50);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let dir = common::out_dir("fuzz_urdf");
    let (mut accepted, mut refused) = (0, 0);
    for n in 0..300 {
        let (a, b) = ranges[rng.random_range(0..ranges.len())];
        let v = [
            "nan", "inf", "-inf", "-1", "0", "1e308", "1e-308", "x", "", "1 2", "-1e9",
        ][rng.random_range(0..11)];
        let text = format!("{}{v}{}", &urdf[..a], &urdf[b..]);
        let path = dir.join(format!("m{n}.urdf"));
        std::fs::write(&path, &text).unwrap();
        let outcome = std::panic::catch_unwind(|| {
            let set = vec![format!("team.urdf={:?}", path.display().to_string())];
            match Scene::load(&common::repo().join("scenes/paper.toml"), &set) {
                Err(e) => Err(e.to_string()),
                Ok(scene) => comanip::setup::build(&scene)
                    .map(|_| ())
                    .map_err(|e| e.to_string()),
            }
        });
        match outcome {
            Err(_) => panic!("URDF mutant {n} ({v} at byte {a}) panicked"),
            Ok(Err(e)) => {
                assert!(
                    e.contains('`'),
                    "URDF mutant {n}: a refusal naming nothing: {e}"
                );
                refused += 1;
            }
            Ok(Ok(())) => accepted += 1,
        }
    }
    println!("300 URDF mutants: {accepted} accepted, {refused} refused");
}
