"""An agent in another language over Zenoh (issue 31, items 3 and 5): python/examples/
zenoh_agent.py, on the JSON wire of docs/deployment.md, drives robot 2 of a lock-step run whose
plant and other agents are comanip's own; with the same law, the run equals the in-process
run with that law (`comanip.run(agents={2: law})`), and the interface's faults stop it naming
the robot and the tick.
"""

import csv
import importlib.util
import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import comanip

REPO = Path(os.environ.get("COMANIP_REPO", Path(__file__).resolve().parents[2]))
BIN = os.environ.get("COMANIP_BIN", str(REPO / "target" / "release" / "comanip"))
HOLD = REPO / "scenes" / "hold.toml"
EXAMPLE = REPO / "python" / "examples" / "zenoh_agent.py"
# A delay and losses, so that the agent's inbox rule is exercised, not only its law.
SET = ["duration_s=1.0", "graph.delay_ticks=1", "graph.loss_probability=0.2"]

_spec = importlib.util.spec_from_file_location("zenoh_agent", EXAMPLE)
zenoh_agent = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(zenoh_agent)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Plant:
    """`comanip run --agents external --wire json` and the Rust agents of every robot but 2."""

    def __init__(self, out, run_id):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.run_id = run_id
        self.out = out
        # Their output goes to files: a pipe nobody reads while the run goes on could fill.
        self.log = open(Path(str(out) + ".log"), "w+")
        sets = [a for s in SET for a in ("--set", s)]
        common = ["--run-id", run_id, "--wire", "json", *sets]
        self.plant = subprocess.Popen(
            [BIN, "run", HOLD, "--agents", "external", "--listen", self.endpoint,
             "--wait-agents-s", "60", "--agent-timeout-ms", "20000", "--out", out, *common],
            stdout=self.log, stderr=subprocess.STDOUT,
        )
        self.agents = [
            subprocess.Popen(
                [BIN, "agent", HOLD, "--robot", str(r), "--connect", self.endpoint, *common],
                stdout=self.log, stderr=subprocess.STDOUT,
            )
            for r in (1, 3)
        ]

    def wait(self):
        """The plant's exit code and summary once the run is over."""
        try:
            self.plant.wait(timeout=120)
        finally:
            for a in self.agents:
                try:
                    a.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    a.kill()
        self.log.seek(0)
        err = self.log.read()
        self.log.close()
        summary = json.loads((Path(self.out) / "summary.json").read_text())
        return self.plant.returncode, summary, err


class Recording:
    """Wraps a law and keeps, per tick, its inbox (sender, sent tick) and its torques: what
    the agent's --log writes."""

    def __init__(self, law):
        self.law = law
        self.ticks = []

    def setup(self, info):
        self.law.setup(info)

    def step(self, sensors, inbox):
        tau = np.asarray(self.law.step(sensors, inbox), dtype=float)
        heard = [[m.sender, m.sent_tick] for m in inbox]
        self.ticks.append({"tick": sensors.tick, "inbox": heard, "torques": tau.tolist()})
        return tau


def metrics(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return {name: np.array([float(r[k]) for r in rows[1:]]) for k, name in enumerate(rows[0])}


# The summary's keys that describe the transport or the wall clock, not the run's figures.
NOT_FIGURES = {"wall_time_s", "real_time_factor", "phase_us_per_tick", "realtime", "transport",
               "messages_delivered", "messages_lost"}


def figures(summary, prefix=""):
    """Every number of the summary outside NOT_FIGURES, by its dotted path."""
    out = {}
    if isinstance(summary, dict):
        for k, v in summary.items():
            if k not in NOT_FIGURES:
                out.update(figures(v, f"{prefix}{k}."))
    elif isinstance(summary, list):
        for i, v in enumerate(summary):
            out.update(figures(v, f"{prefix}{i}."))
    elif isinstance(summary, (int, float)) and not isinstance(summary, bool):
        out[prefix.rstrip(".")] = float(summary)
    return out


def test_a_python_agent_over_zenoh_equals_the_law_in_process(tmp_path):
    # In process: robot 2's law is the example's, through comanip.run.
    law = Recording(zenoh_agent.HoldStill())
    set_ = dict(s.split("=", 1) for s in SET)
    inproc = comanip.run(
        HOLD, set={k: float(v) if "." in v else int(v) for k, v in set_.items()},
        out=tmp_path / "in_process", agents={2: law},
    )
    assert inproc.summary["status"] == "completed", inproc.summary["error"]

    # Over Zenoh: the example as its own process, the plant and robots 1 and 3 in Rust.
    plant = Plant(tmp_path / "zenoh", "py-equal")
    log = tmp_path / "agent2.jsonl"
    agent = subprocess.run(
        [sys.executable, EXAMPLE, HOLD, "--robot", "2", "--run-id", plant.run_id,
         "--connect", plant.endpoint, "--log", log, *[a for s in SET for a in ("--set", s)]],
        capture_output=True, text=True, timeout=180,
    )
    rc, summary, err = plant.wait()
    assert agent.returncode == 0, agent.stderr
    assert rc == 0 and summary["status"] == "completed", (summary.get("error"), err)

    # Robot 2's torques and inbox, tick by tick.
    over = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(over) == len(law.ticks) == 1000
    worst = max(
        float(np.max(np.abs(np.array(a["torques"]) - np.array(b["torques"]))))
        for a, b in zip(over, law.ticks)
    )
    heard = sum(len(t["inbox"]) for t in over)
    print(f"robot 2: 1000 ticks, largest torque difference {worst:.1e} N·m; "
          f"{heard} messages heard (of 2 × 999 sent: the loss draw dropped {1998 - heard})")
    assert worst <= 1e-9
    assert [t["inbox"] for t in over] == [t["inbox"] for t in law.ticks]
    assert [t["tick"] for t in over] == list(range(1000))
    assert 0 < 1998 - heard < 1998 * 0.3, "losses at p = 0.2"

    # The run's figures and every recorded signal.
    want, got = figures(inproc.summary), figures(summary)
    assert want.keys() == got.keys() and len(want) >= 20, sorted(set(want) ^ set(got))
    worst_figure = max(abs(got[k] - want[k]) / (1 + abs(want[k])) for k in want)
    a, b = metrics(tmp_path / "in_process" / "metrics.csv"), metrics(tmp_path / "zenoh" / "metrics.csv")
    assert a.keys() == b.keys()
    worst_signal = max(float(np.max(np.abs(a[k] - b[k]) / (1 + np.abs(a[k])))) for k in a)
    print(f"{len(want)} summary figures: largest difference {worst_figure:.1e}; "
          f"{len(a)} metrics.csv columns: largest difference {worst_signal:.1e} (relative to 1 + |x|)")
    assert worst_figure <= 1e-9 and worst_signal <= 1e-9


class Faulty(zenoh_agent.HoldStill):
    """The hold law until tick 30, then one fault."""

    def __init__(self, fault):
        self.fault = fault

    def step(self, sensors, inbox):
        tau = super().step(sensors, inbox)
        if sensors.tick < 30:
            return tau
        if self.fault == "raise":
            raise ValueError("a bug in the law")
        if self.fault == "nan":
            tau[3] = float("nan")
            return tau
        if self.fault == "count":
            return tau[:-1]
        return tau, np.zeros(65)  # "payload": over the limit of 64


@pytest.mark.parametrize(
    "fault, says",
    [
        ("raise", ["robot 2 at tick 30: its Python law raised:", "Traceback", "ValueError: a bug in the law"]),
        ("nan", ["robot 2 at tick 30: it answered with a reply in JSON that does not parse",
                 "NaN and infinities are not JSON numbers"]),
        ("count", ["robot 2 at tick 30: its agent returned 7 torques, expected 8"]),
        ("payload", ["robot 2 at tick 30: its law's message carries 65 numbers, more than the limit of 64"]),
    ],
)
def test_a_faulty_agent_over_zenoh_stops_the_run_naming_robot_and_tick(tmp_path, fault, says):
    plant = Plant(tmp_path / "out", f"py-{fault}")
    done = {}
    agent = threading.Thread(
        target=lambda: done.update(rc=zenoh_agent.serve(
            Faulty(fault), str(HOLD), 2, run_id=plant.run_id, connect=[plant.endpoint],
            set=SET, plant_timeout_s=20,
        )),
        daemon=True,
    )
    agent.start()
    rc, summary, err = plant.wait()
    agent.join(timeout=30)
    print(f"{fault}: {summary['error']}")
    assert rc != 0 and summary["status"] == "failed"
    for s in says:
        assert s in summary["error"], (s, summary["error"])
    # The recording stays readable: the metrics hold the ticks before the fault.
    assert len(metrics(tmp_path / "out" / "metrics.csv")["time_s"]) >= 30
    # The agent ended too: on its own failure (1); otherwise on the plant's End (0) or, when
    # the plant's session closes first, on the plant leaving (1).
    assert done.get("rc") in ((1,) if fault == "raise" else (0, 1)), done
