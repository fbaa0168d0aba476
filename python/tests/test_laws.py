"""Python laws (issue 31, items 2 and 5): `comanip.run(scene, agents=…)` runs a Python object's
`step` as a robot's law. Checked against the built-in hold law (the same formula in Python gives
the same run), the bus's delay and loss, and the interface's refusals.
"""

import importlib.util
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import comanip

REPO = Path(os.environ.get("COMANIP_REPO", Path(__file__).resolve().parents[2]))
HOLD = REPO / "scenes" / "hold.toml"
PAPER = REPO / "scenes" / "paper.toml"


# The hold law on this interface is the example agent's (python/examples/zenoh_agent.py), so
# that the in-process and the Zenoh tests run one and the same law.
_spec = importlib.util.spec_from_file_location(
    "zenoh_agent", REPO / "python" / "examples" / "zenoh_agent.py"
)
zenoh_agent = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(zenoh_agent)


class HoldInPython(zenoh_agent.HoldStill):
    """The built-in hold law (src/control/hold.rs) written on the Python interface (a joint PD
    around the initial joints, the URDF's gravity, viscous friction, and the robot's 1/N share
    of the object's weight at Σ_h through its own Jacobian), keeping the torques it returns."""

    def setup(self, info):
        super().setup(info)
        self.torques = []

    def step(self, sensors, inbox):
        tau = super().step(sensors, inbox)
        self.torques.append(tau)
        return tau


def physics_columns(metrics):
    """The columns a law's torques decide (not the paper's estimates, which the Python law
    does not compute): the object, the grasp wrenches and separations, the torques."""
    keep = ("plots/object/", "grasp_wrench", "grasp_separation", "torque_norm")
    return {k: v for k, v in metrics.items() if any(p in k for p in keep)}


def test_the_hold_law_in_python_reproduces_the_built_in():
    built_in = comanip.run(HOLD, duration=1.0)
    laws = [HoldInPython() for _ in range(3)]
    python = comanip.run(HOLD, duration=1.0, agents=laws)
    assert python.summary["status"] == "completed", python.summary["error"]
    want, got = physics_columns(built_in.metrics), physics_columns(python.metrics)
    assert len(want) >= 31 and want.keys() == got.keys()
    worst = max(
        float(np.max(np.abs(got[k] - want[k]) / (1.0 + np.abs(want[k])))) for k in want
    )
    print(f"{len(want)} columns over 1000 ticks: largest difference {worst:.2e} (relative to 1 + |x|)")
    assert worst < 1e-9
    # The torques reached the plant: the recorded ‖τ_i‖ is the law's own, tick by tick.
    for r, law in enumerate(laws, start=1):
        norms = np.linalg.norm(np.array(law.torques), axis=1)
        recorded = python.metrics[f"plots/robot_{r}/torque_norm"]
        assert np.max(np.abs(norms - recorded)) < 1e-9 * np.max(norms)


class Echo:
    """Sends (its robot, the tick) and keeps what it hears; holds still with zero torques
    on top of the hold law it wraps."""

    def __init__(self):
        self.hold = HoldInPython()
        self.heard = []

    def setup(self, info):
        self.hold.setup(info)
        self.robot = info["robot"]
        self.neighbours = info["neighbours"]

    def step(self, sensors, inbox):
        self.heard.append((sensors.tick, [(m.sender, m.sent_tick, m.payload.copy()) for m in inbox]))
        return self.hold.step(sensors, inbox), [float(self.robot), float(sensors.tick)]


@pytest.mark.parametrize("delay", [0, 3])
def test_messages_travel_the_graph_with_its_delay(delay):
    laws = [Echo() for _ in range(3)]
    r = comanip.run(HOLD, duration=0.2, set={"graph.delay_ticks": delay}, agents=laws)
    assert r.summary["status"] == "completed", r.summary["error"]
    for law in laws:
        for tick, inbox in law.heard:
            # What is read at tick k was sent at k − 1 − d, by the robot's graph neighbours.
            want = sorted(law.neighbours) if tick > delay else []
            assert sorted(s for s, _, _ in inbox) == want, (law.robot, tick, inbox)
            for sender, sent, payload in inbox:
                assert sent == tick - 1 - delay
                assert payload.tolist() == [float(sender), float(sent)]
    print(f"delay {delay}: robot 1 heard {laws[0].neighbours} at every tick after {delay}")


def test_messages_are_lost_with_the_scenes_probability():
    laws = [Echo() for _ in range(3)]
    p, ticks = 0.3, 1000
    r = comanip.run(HOLD, duration=ticks * 1e-3, set={"graph.loss_probability": p}, agents=laws)
    assert r.summary["status"] == "completed", r.summary["error"]
    # The line 1–2–3 carries 4 messages a tick; those of the last tick are never read.
    sent = 4 * ticks
    delivered, lost = r.summary["messages_delivered"], r.summary["messages_lost"]
    heard = sum(len(inbox) for law in laws for _, inbox in law.heard)
    sigma = math.sqrt(sent * p * (1 - p))
    print(f"delivered {delivered} of {sent}, heard {heard}; expected {sent * (1 - p):.0f} ± {sigma:.0f} (1σ)")
    assert delivered + lost == sent
    assert abs(delivered - sent * (1 - p)) < 4 * sigma
    assert 0 <= delivered - heard <= 4


class Faulty(HoldInPython):
    """The hold law, until robot 2's tick 50."""

    def __init__(self, fault):
        self.fault = fault

    def step(self, sensors, inbox):
        tau = super().step(sensors, inbox)
        if sensors.tick == 50 and sensors.robot == 2:
            if self.fault == "raise":
                return divide_by_zero(sensors.tick)
            if self.fault == "length":
                return tau[:-1]
            if self.fault == "nan":
                tau[3] = float("nan")
            if self.fault == "payload":
                return tau, np.zeros(65)
            if self.fault == "type":
                return "eight torques"
        return tau


def divide_by_zero(tick):
    return tick / 0


@pytest.mark.parametrize(
    "fault, words",
    [
        ("raise", ["its Python law raised", "Traceback", "divide_by_zero", "ZeroDivisionError"]),
        ("length", ["returned 7 torques, expected 8"]),
        ("nan", ["non-finite torque", "robot 2"]),
        ("payload", ["65 numbers, more than the limit of 64"]),
        ("type", ["its Python law raised", "TypeError"]),
    ],
)
def test_a_faulty_python_law_stops_the_run_naming_the_robot_and_the_tick(tmp_path, fault, words):
    out = tmp_path / fault
    r = comanip.run(HOLD, duration=0.2, out=out, agents=[Faulty(fault) for _ in range(3)])
    error = r.summary["error"]
    print(f"{fault}: {error}")
    assert r.summary["status"] == "failed"
    assert "robot 2" in error and "tick 50" in error
    for w in words:
        assert w in error, w
    # The files stay whole: the summary and every tick before the fault.
    assert (out / "summary.json").exists() and (out / "run.rrd").stat().st_size > 0
    assert len(r.metrics["time_s"]) >= 50


def test_agents_are_refused_naming_what_is_wrong():
    with pytest.raises(comanip.SceneError, match="robot 4 is not in the team of 3"):
        comanip.run(HOLD, duration=0.01, agents={4: HoldInPython()})
    with pytest.raises(TypeError, match=r"agents\[2\]: a int has no step"):
        comanip.run(HOLD, duration=0.01, agents={2: 5})
    with pytest.raises(TypeError, match="not a robot number"):
        comanip.run(HOLD, duration=0.01, agents={"2": HoldInPython()})


def test_a_python_law_beside_the_papers_on_the_other_robots():
    """Robot 3 holds in Python while robots 1 and 2 run the scene's own law: the two built-in
    agents' messages reach the Python law with the paper's fields."""
    law = Echo()
    r = comanip.run(PAPER, duration=0.1, set={"team.leader_layer": "reference"}, agents={3: law})
    assert r.summary["status"] == "completed", r.summary["error"]
    tick, inbox = law.heard[-1]
    assert [s for s, _, _ in inbox] == [2]
    print(f"robot 3 hears robot 2 at tick {tick}")


def test_a_python_pd_law_on_every_robot_reports_its_speed():
    """Not a test of time (tests never assert it): it prints what python/benchmarks measures."""
    sys.path.insert(0, str(REPO / "python" / "benchmarks"))
    from python_law import PD  # the benchmark's own law

    t = time.perf_counter()
    r = comanip.run(HOLD, duration=1.0, agents=[PD() for _ in range(3)])
    wall = time.perf_counter() - t
    assert r.summary["status"] == "completed", r.summary["error"]
    print(f"N = 3, a Python PD law on every robot: {1.0 / wall:.1f}x real time ({wall * 1e3:.0f} µs per tick)")


class Signalling(HoldInPython):
    """The hold law declaring two signals of its own."""

    signals = ["tick", "own_torque_norm"]

    def __init__(self, wrong=False):
        self.wrong = wrong

    def step(self, sensors, inbox):
        tau = super().step(sensors, inbox)
        values = [float(sensors.tick), float(np.linalg.norm(tau))]
        return tau, [], values[: 1 if self.wrong and sensors.tick == 20 else 2]


def test_a_laws_declared_signals_are_recorded():
    r = comanip.run(HOLD, duration=0.2, agents={2: Signalling()})
    assert r.summary["status"] == "completed", r.summary["error"]
    ticks = r.metrics["plots/robot_2/signals/tick"]
    assert ticks.tolist() == list(range(200))
    own = r.metrics["plots/robot_2/signals/own_torque_norm"]
    worst = float(np.max(np.abs(own - r.metrics["plots/robot_2/torque_norm"])))
    print(f"the law's own ‖τ‖ against the recorded ‖τ_2‖: largest difference {worst:.1e}")
    assert worst <= 1e-12
    assert not any("robot_1/signals" in k for k in r.metrics), "robot 1 declared none"
    bad = comanip.run(HOLD, duration=0.2, agents={2: Signalling(wrong=True)})
    assert bad.summary["status"] == "failed"
    assert "robot 2 at tick 20: its Python law returned 1 signal values for its 2 declared" in bad.summary["error"], bad.summary["error"]
