"""The Python package against the CLI (issue 15). Run by `cargo test --release` (tests/python.rs),
which builds the package into a virtual environment and sets COMANIP_BIN (the CLI) and
COMANIP_REPO; by hand: `pip install ./python pytest ray` and the same two variables.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import comanip

REPO = Path(os.environ.get("COMANIP_REPO", Path(__file__).resolve().parents[2]))
BIN = os.environ.get("COMANIP_BIN", str(REPO / "target" / "release" / "comanip"))
PAPER = REPO / "scenes" / "paper.toml"
# Wall-clock figures differ between any two runs; everything else must be equal.
TIMING = {"wall_time_s", "real_time_factor", "phase_us_per_tick", "realtime"}


def cli(*args, check=True):
    p = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"{args}: {p.stderr}")
    return p


def read_csv_columns(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        rows = list(r)
    return header, {h: np.array([float(row[k]) for row in rows]) for k, h in enumerate(header)}


def without_timing(summary):
    return {k: v for k, v in summary.items() if k not in TIMING}


def test_run_matches_the_cli_bit_for_bit(tmp_path):
    cli("run", PAPER, "--duration", 1, "--out", tmp_path / "cli", "--set", "record.rrd=false")
    want = json.loads((tmp_path / "cli" / "summary.json").read_text())
    header, columns = read_csv_columns(tmp_path / "cli" / "metrics.csv")
    r = comanip.run(PAPER, duration=1.0)
    assert r.out is None
    assert without_timing(r.summary) == without_timing(want)
    assert list(r.metrics) == header, "same columns, same order"
    for name in header:
        a, b = r.metrics[name], columns[name]
        assert a.dtype == np.float64 and a.shape == b.shape
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64)), name
    print(f"{len(header)} columns x {len(columns['time_s'])} ticks equal bit for bit")


def test_run_writes_its_files_and_refuses_a_non_empty_folder(tmp_path):
    out = tmp_path / "py"
    r = comanip.run(PAPER, set={"record.rrd": False}, out=out, duration=0.2)
    assert r.summary["status"] == "completed" and r.out == out
    assert json.loads((out / "summary.json").read_text())["ticks"] == 200
    header, columns = read_csv_columns(out / "metrics.csv")
    assert np.array_equal(columns[header[1]], r.metrics[header[1]])
    with pytest.raises(OSError, match="force=True"):
        comanip.run(PAPER, out=out, duration=0.1)
    assert comanip.run(PAPER, out=out, duration=0.1, force=True).summary["ticks"] == 100


def test_check_and_its_errors_match_the_cli():
    s = comanip.check(PAPER, {"team.n": 4, "graph.topology": "ring"})
    assert s["team"]["n"] == 4 and s["graph"]["topology"] == "ring"
    assert s["gains"]["lambda"] == 0.998  # a default resolved (Table 2)
    for bad in [{"team.n": 1}, {"gains.lambda": 1.5}, {"team.leader": 9}, {"nope": 1}]:
        with pytest.raises(comanip.SceneError) as e:
            comanip.check(PAPER, bad)
        args = []
        for o in comanip.overrides(bad):
            args += ["--set", o]
        p = cli("check", PAPER, *args, check=False)
        assert p.returncode != 0
        assert p.stderr.strip() == f"error: {e.value}", (p.stderr, str(e.value))
    with pytest.raises(TypeError, match="set\\['gains.k_f'\\]"):
        comanip.check(PAPER, {"gains.k_f": object()})


def sweep_cli(tmp_path, grid, *extra):
    args = []
    for k, vs in grid.items():
        args += ["--set-grid", f"{k}=" + ",".join(map(str, vs))]
    cli("sweep", PAPER, *args, *extra, "--out", tmp_path / "cli-sweep")
    with open(tmp_path / "cli-sweep" / "sweep.csv", newline="") as f:
        return [{k: comanip._cell(v) for k, v in row.items()} for row in csv.DictReader(f)]


def rows_without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


GRID = {"gains.r_v": [0.1, 10.0], "seed": [1, 2]}
SWEEP_SET = {"duration_s": 0.3, "record.rrd": False, "record.metrics": False}


def test_local_sweep_rows_equal_the_cli_sweep_csv(tmp_path):
    want = sweep_cli(tmp_path, GRID, *sum((["--set", o] for o in comanip.overrides(SWEEP_SET)), []))
    got = comanip.sweep(PAPER, GRID, set=SWEEP_SET, out=tmp_path / "py-sweep")
    assert len(got) == 4 and [r["status"] for r in got] == ["completed"] * 4
    assert rows_without_timing(got) == rows_without_timing(want)
    assert (tmp_path / "py-sweep" / "sweep.csv").exists()


def test_ray_sweep_rows_equal_the_cli_sweep_csv(tmp_path):
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        want = sweep_cli(tmp_path, GRID, *sum((["--set", o] for o in comanip.overrides(SWEEP_SET)), []))
        t = time.time()
        got = comanip.sweep(PAPER, GRID, set=SWEEP_SET, out=tmp_path / "ray-sweep", backend="ray")
        print(f"2 x 2 sweep on a local Ray cluster (num_cpus=2): {time.time() - t:.1f} s")
        assert rows_without_timing(got) == rows_without_timing(want)
        # A point that fails is a row with its status and error, not a lost sweep: a 1e9 N/m
        # human diverges at once, the other point completes.
        mixed = comanip.sweep(
            PAPER, {"human.stiffness.x": [[[0.0, 50.0]], [[0.0, 1e9]]]},
            set={**SWEEP_SET, "duration_s": 0.1}, backend="ray", out=tmp_path / "ray-mixed",
        )
        print([(r["status"], r["error"]) for r in mixed])
        assert [r["status"] for r in mixed] == ["completed", "failed"]
        assert "diverged" in mixed[1]["error"] or "non-finite" in mixed[1]["error"]
    finally:
        ray.shutdown()


def test_two_threads_run_in_parallel_and_agree():
    kw = dict(set={"record.rrd": False}, duration=1.5)
    t = time.time()
    serial = [comanip.run(PAPER, **kw) for _ in range(2)]
    t_serial = time.time() - t
    results = [None, None]

    def work(k):
        results[k] = comanip.run(PAPER, **kw)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    t = time.time()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    t_parallel = time.time() - t
    print(f"two runs in a row {t_serial:.2f} s, in two threads {t_parallel:.2f} s "
          f"(ratio {t_parallel / t_serial:.2f}; the GIL is released while a run steps)")
    for r in results:
        assert without_timing(r.summary) == without_timing(serial[0].summary)
        for name in r.metrics:
            assert np.array_equal(r.metrics[name], serial[0].metrics[name]), name


def test_ctrl_c_interrupts_a_run_and_leaves_readable_files(tmp_path):
    out = tmp_path / "interrupted"
    # Python turns SIGINT into KeyboardInterrupt unless it started with SIGINT ignored (a job
    # put in the background by a non-interactive shell, as a CI runner may be): install the
    # interactive behaviour for this test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    main = threading.get_ident()
    timer = threading.Timer(0.5, lambda: signal.pthread_kill(main, signal.SIGINT))
    timer.start()
    t = time.time()
    with pytest.raises(KeyboardInterrupt):
        comanip.run(PAPER, out=out, duration=60.0)
    took = time.time() - t
    timer.cancel()
    signal.signal(signal.SIGINT, previous)
    summary = json.loads((out / "summary.json").read_text())
    print(f"interrupted after {took:.2f} s at t = {summary['sim_time_s']:.3f} s simulated")
    assert summary["status"] == "interrupted" and summary["ticks"] < 60_000
    assert took < 5.0
    assert (out / "run.rrd").stat().st_size > 0


def test_cli_sweep_backend_ray_drives_the_same_path(tmp_path):
    extra = sum((["--set", o] for o in comanip.overrides(SWEEP_SET)), [])
    want = sweep_cli(tmp_path, GRID, *extra)
    grid_args = sum((["--set-grid", f"{k}=" + ",".join(map(str, v))] for k, v in GRID.items()), [])
    env = {**os.environ, "COMANIP_PYTHON": sys.executable, "RAY_USAGE_STATS_ENABLED": "0"}
    p = subprocess.run(
        [BIN, "sweep", PAPER, *grid_args, *extra, "--out", tmp_path / "cli-ray", "--backend", "ray"],
        capture_output=True, text=True, env=env,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    with open(tmp_path / "cli-ray" / "sweep.csv", newline="") as f:
        got = [{k: comanip._cell(v) for k, v in row.items()} for row in csv.DictReader(f)]
    assert rows_without_timing(got) == rows_without_timing(want)
    # Without the package the CLI says what to install.
    p = subprocess.run(
        [BIN, "sweep", PAPER, *grid_args, "--out", tmp_path / "no-py", "--backend", "ray"],
        capture_output=True, text=True, env={**env, "COMANIP_PYTHON": "/nonexistent/python3"},
    )
    assert p.returncode != 0 and "COMANIP_PYTHON" in p.stderr, p.stderr


def test_the_python_pages_example_runs(tmp_path):
    p = subprocess.run(
        [sys.executable, REPO / "python" / "examples" / "quickstart.py", PAPER, tmp_path],
        capture_output=True, text=True, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"},
    )
    print(p.stdout[-1500:])
    assert p.returncode == 0, p.stderr[-3000:]
    assert (tmp_path / "object_vs_x_v.png").stat().st_size > 1000
