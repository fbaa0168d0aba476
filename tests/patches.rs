//! Issue 29, item 8: the vendored rapier can be trusted and upgraded. The published
//! rapier3d-f64 0.36.1 (from cargo's registry, fetched if absent) with the diffs of
//! `patches/series` applied in order (`git apply`) is `patches/rapier3d-f64` file by file;
//! every hunk of every diff carries a `PATCH (comanip` marker; and rapier's own test suite
//! passes on the patched tree (with the crate's tests, which are not vendored).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

/// The published crate's version the patches are on.
const VERSION: &str = "0.36.1";
/// Files cargo adds to a published crate's source that the vendored copy leaves out.
const REGISTRY_ONLY: &[&str] = &[
    ".cargo-ok",
    ".cargo_vcs_info.json",
    "Cargo.lock",
    "Cargo.toml.orig",
];
/// The last diff of the series: the crate's tests left out of the vendored copy.
const VENDORING: &str = "rapier3d-f64-vendoring.diff";

fn patches() -> PathBuf {
    common::repo().join("patches")
}

fn series() -> Vec<String> {
    std::fs::read_to_string(patches().join("series"))
        .expect("patches/series")
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(String::from)
        .collect()
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The published crate's source directory, through `cargo metadata` on a throwaway manifest
/// that depends on it without the patch (cargo downloads it into its registry if needed).
fn published() -> PathBuf {
    let dir = common::repo().join("target/tmp/rapier-published");
    std::fs::create_dir_all(dir.join("src")).unwrap();
    std::fs::write(
        dir.join("Cargo.toml"),
        format!(
            "[package]\nname = \"rapier-published\"\nversion = \"0.0.0\"\nedition = \"2021\"\n\
             [dependencies]\nrapier3d-f64 = \"={VERSION}\"\n[workspace]\n"
        ),
    )
    .unwrap();
    std::fs::write(dir.join("src/lib.rs"), "").unwrap();
    let json = run(Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--manifest-path"])
        .arg(dir.join("Cargo.toml")));
    let meta: serde_json::Value = serde_json::from_str(&json).unwrap();
    let manifest = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "rapier3d-f64" && p["version"] == VERSION)
        .expect("rapier3d-f64 in the metadata")["manifest_path"]
        .as_str()
        .unwrap()
        .to_owned();
    PathBuf::from(manifest).parent().unwrap().to_path_buf()
}

fn copy_tree(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// Every file under `root` by its relative path.
fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

/// `git apply` of `diff` in `dir`, with git kept from finding the repository above it.
fn apply(dir: &Path, diff: &Path) {
    run(Command::new("git")
        .current_dir(dir)
        .env("GIT_CEILING_DIRECTORIES", dir.parent().unwrap())
        .args(["apply", "--whitespace=nowarn"])
        .arg(diff));
}

#[test]
fn the_vendored_rapier_is_the_published_crate_with_the_series_applied() {
    let series = series();
    assert_eq!(series.last().map(String::as_str), Some(VENDORING));
    let on_disk: Vec<String> = std::fs::read_dir(patches())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".diff"))
        .collect();
    for d in &on_disk {
        assert!(series.contains(d), "{d} is not in patches/series");
    }

    // Every hunk of every change is marked (the vendoring diff only removes the tests).
    let mut hunks = 0;
    for d in series.iter().filter(|d| *d != VENDORING) {
        let text = std::fs::read_to_string(patches().join(d)).unwrap();
        for (k, hunk) in text.split("\n@@ ").skip(1).enumerate() {
            let body = hunk.split("\ndiff --git ").next().unwrap();
            assert!(
                body.contains("PATCH (comanip"),
                "{d}, hunk {}: no `PATCH (comanip` marker:\n@@ {}",
                k + 1,
                body.lines().take(8).collect::<Vec<_>>().join("\n")
            );
            hunks += 1;
        }
    }

    let src = published();
    let work = common::repo().join("target/tmp/rapier-applied");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    copy_tree(&src, &work);
    for d in &series {
        apply(&work, &patches().join(d));
    }
    let mut applied = files(&work);
    for f in REGISTRY_ONLY {
        applied.remove(*f);
    }
    let vendored = files(&patches().join("rapier3d-f64"));
    let only_applied: Vec<_> = applied
        .keys()
        .filter(|k| !vendored.contains_key(*k))
        .collect();
    let only_vendored: Vec<_> = vendored
        .keys()
        .filter(|k| !applied.contains_key(*k))
        .collect();
    let differ: Vec<_> = applied
        .iter()
        .filter(|(k, v)| vendored.get(*k).is_some_and(|w| w != *v))
        .map(|(k, _)| k)
        .collect();
    println!(
        "{} diffs ({hunks} hunks, every one marked) on {} give {} files; only in the applied \
         tree {only_applied:?}, only vendored {only_vendored:?}, different {differ:?}",
        series.len(),
        src.display(),
        applied.len()
    );
    assert!(only_applied.is_empty() && only_vendored.is_empty() && differ.is_empty());
}

/// rapier's own unit and integration tests on the published crate with every patch but the
/// vendoring one (so its tests are there): all pass, as on the published crate.
#[test]
fn rapiers_own_tests_pass_on_the_patched_tree() {
    let series = series();
    let src = published();
    let work = common::repo().join("target/tmp/rapier-tested");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    copy_tree(&src, &work);
    for d in series.iter().filter(|d| *d != VENDORING) {
        apply(&work, &patches().join(d));
    }
    // Its own workspace and target dir: nothing shared with comanip's build.
    let manifest = work.join("Cargo.toml");
    let mut toml = std::fs::read_to_string(&manifest).unwrap();
    toml.push_str("\n[workspace]\n");
    std::fs::write(&manifest, toml).unwrap();
    let out = Command::new(env!("CARGO"))
        .current_dir(&work)
        .env(
            "CARGO_TARGET_DIR",
            common::repo().join("target/rapier-tests"),
        )
        .args(["test", "--release", "--lib", "--tests"])
        .output()
        .expect("cargo test on the patched rapier");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let results: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("test result"))
        .collect();
    println!("rapier {VERSION} patched: {results:?}");
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let passed: usize = results
        .iter()
        .filter_map(|l| {
            l.split(". ")
                .nth(1)?
                .split(' ')
                .next()?
                .parse::<usize>()
                .ok()
        })
        .sum();
    // 0.36.1 has 75 unit tests and 1 integration test.
    assert_eq!(passed, 76, "{results:?}");
}
