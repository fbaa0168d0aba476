"""One robot's controller in its own process, written in Python on the Zenoh wire
(docs/deployment.md, "An agent in another language"): it drives one robot of a lock-step run
while the plant and the other robots' agents are comanip's own.

    comanip run scenes/hold.toml --agents external --wire json --listen tcp/127.0.0.1:7447
    comanip agent scenes/hold.toml --robot 1 --wire json --connect tcp/127.0.0.1:7447 &
    comanip agent scenes/hold.toml --robot 3 --wire json --connect tcp/127.0.0.1:7447 &
    python python/examples/zenoh_agent.py scenes/hold.toml --robot 2 --connect tcp/127.0.0.1:7447

Everything on the wire is JSON (Zenoh encoding ``application/json``): the plant's sensors,
the neighbours' messages, this agent's message and its reply. The law is an ordinary Python
law (docs/controllers.md, "Writing one in Python"): ``setup(info)``, then ``step(sensors,
inbox)`` returning the torques or ``(torques, payload)``; ``--law module:Class`` runs another.
``comanip.agent_setup`` builds the robot's agent from the scene (its model, its gains, the
scene's fingerprint that every reply carries); the wire itself is this file and the
``zenoh`` package (eclipse-zenoh on PyPI) only.
"""

from __future__ import annotations

import argparse
import importlib
import json
import queue
import sys
import time
import traceback
from types import SimpleNamespace
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import zenoh

import comanip


def rotation(q):
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


class HoldStill:
    """The built-in hold law (src/control/hold.rs) on the Python interface: a joint PD around
    the initial joints, the URDF's gravity, viscous friction, and the robot's 1/N share of the
    object's weight at Σ_h through its own Jacobian."""

    def setup(self, info):
        self.info = info
        self.model = info["model"]
        self.kp = info["gains"]["hold_kp"]
        self.kd = info["gains"]["hold_kd"]
        self.q0 = info["q_initial"]

    def step(self, sensors, inbox):
        info = self.info
        frame = self.model.frame(sensors.q, sensors.qd)
        weight = info["object"]["mass_kg"] * info["gravity"]
        r_hc = rotation(frame["orientation"]) @ info["object"]["com_in_h"]
        share = np.concatenate([-weight, -np.cross(r_hc, weight)]) / info["team_size"]
        return (
            self.kp * (self.q0 - sensors.q)
            - self.kd * sensors.qd
            + self.model.gravity(sensors.q)
            + sensors.qd * info["joint_friction"]
            + frame["jacobian"].T @ share
        )


def _array(v):
    return None if v is None else np.asarray(v, dtype=np.float64)


def sensors_of(robot: int, s: Dict[str, Any]) -> SimpleNamespace:
    """The plant's ``{"Sensors": {...}}`` as the fields of ``comanip.Sensors``."""
    return SimpleNamespace(
        robot=robot,
        tick=s["tick"],
        time_s=s["time_s"],
        q=_array(s["q"]),
        qd=_array(s["qd"]),
        grasp_wrench=_array(s["grasp_wrench"]),
    )


def message_of(m: Dict[str, Any]) -> SimpleNamespace:
    """A neighbour's message as the fields of ``comanip.Message`` (sender 1-based; on the wire
    ``from`` is 0-based)."""
    return SimpleNamespace(
        sender=m["from"] + 1,
        sent_tick=m["sent_tick"],
        position=_array(m["pose"]["translation"]),
        orientation=_array(m["pose"]["rotation"]),
        twist=_array(m["twist"]),
        human_wrench=_array(m.get("human_wrench")),
        consensus_first_stage=_array(m.get("consensus_first_stage")),
        chi_v=_array(m.get("chi_v")),
        chi_valid_tick=m.get("chi_valid_tick", m["sent_tick"]),
        payload=_array(m.get("payload", [])),
    )


def numbers(v) -> List[float]:
    """A law's torques or payload as JSON numbers (a NaN stays NaN: the plant refuses it)."""
    return [float(x) for x in np.asarray(v, dtype=np.float64).ravel()]


class Inbox:
    """The lock-step rule (as `comanip agent`'s): tick k steps on the neighbours' messages
    sent at k − 1 − delay, in sender order, except those the loss draw drops."""

    def __init__(self, robot: int, setup: Dict[str, Any]):
        self.robot = robot
        self.neighbours = setup["neighbours"]
        self.delay = setup["delay_ticks"]
        self.loss = setup["loss_probability"]
        self.seed = setup["seed"]
        self.held: Dict[tuple, Dict[str, Any]] = {}
        self.counts = {"delivered": 0, "lost": 0, "late": 0, "refused": 0}

    def lost(self, sender: int, sent_tick: int) -> bool:
        return comanip.message_lost(self.seed, sender, self.robot, sent_tick, self.loss)

    def receive(self, sender: int, m: Optional[Dict[str, Any]]):
        if m is None or m.get("from") != sender - 1:
            self.counts["refused"] += 1
        elif self.lost(sender, m["sent_tick"]):
            self.counts["lost"] += 1
        else:
            self.held[(m["sent_tick"], sender)] = m

    def take_for(self, tick: int) -> Optional[List[Dict[str, Any]]]:
        due = tick - 1 - self.delay
        if due < 0:
            return []
        expected = [j for j in self.neighbours if not self.lost(j, due)]
        if any((due, j) not in self.held for j in expected):
            return None  # a neighbour's message of this tick is still on its way
        inbox = [self.held.pop((due, j)) for j in self.neighbours if (due, j) in self.held]
        self.held = {k: v for k, v in self.held.items() if k[0] > due}
        self.counts["delivered"] += len(inbox)
        return inbox


def serve(
    law: Any,
    scene: str,
    robot: int,
    run_id: str = "comanip",
    connect: Sequence[str] = ("tcp/127.0.0.1:7447",),
    set: Sequence[str] = (),
    wait_plant_s: float = 300.0,
    plant_timeout_s: float = 10.0,
    log: Optional[str] = None,
) -> int:
    """Runs robot ``robot``'s agent with ``law`` until the plant ends the run (returns 0) or
    the law fails or the plant goes away (returns 1, having said why)."""
    setup = comanip.agent_setup(scene, robot, law, list(set))
    inbox = Inbox(robot, setup)
    prefix = f"comanip/{run_id}/robot"
    key = lambda i, what: f"{prefix}/{i}/{what}"  # noqa: E731

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Keep trying the plant's endpoint (it may start after this agent), as `comanip agent` does.
    wait_ms = int(wait_plant_s * 1000)
    conf.insert_json5("connect/timeout_ms", f"{{ router: -1, peer: -1, client: {wait_ms} }}")
    conf.insert_json5(
        "connect/retry", "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }"
    )
    session = zenoh.open(conf)

    events: "queue.Queue[tuple]" = queue.Queue()

    def parse(sample) -> Optional[Any]:
        try:
            return json.loads(sample.payload.to_bytes())
        except ValueError:
            return None  # counted as refused (a message) or ignored (sensors)

    subscribers = [
        session.declare_subscriber(key(robot, "sensors"), lambda s: events.put(("sensors", parse(s))))
    ]
    for j in setup["neighbours"]:
        subscribers.append(
            session.declare_subscriber(
                key(j, "message"), lambda s, j=j: events.put(("message", j, parse(s)))
            )
        )
    subscribers.append(
        session.liveliness().declare_subscriber(
            f"comanip/{run_id}/plant",
            lambda s: events.put(("plant_left",)) if s.kind == zenoh.SampleKind.DELETE else None,
        )
    )
    json_publisher = lambda k: session.declare_publisher(  # noqa: E731
        k,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.BLOCK,
        express=True,
    )
    message_pub = json_publisher(key(robot, "message"))
    reply_pub = json_publisher(key(robot, "torques"))
    # Declared last: when the plant sees it, every subscription above is in place.
    token = session.liveliness().declare_token(key(robot, "alive"))
    log_file = open(log, "w") if log else None

    def report(text: str) -> int:
        session.put(
            key(robot, "error"),
            text.encode(),
            encoding=zenoh.Encoding.TEXT_PLAIN,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        print(f"robot {robot}'s agent: {text}", file=sys.stderr)
        return 1

    pending = None
    started = False
    try:
        while True:
            try:
                event = events.get(timeout=plant_timeout_s if started else wait_plant_s)
            except queue.Empty:
                print(f"robot {robot}'s agent: no word from the plant; exiting", file=sys.stderr)
                return 1
            if event[0] == "sensors":
                if event[1] == "End":
                    return 0
                if isinstance(event[1], dict) and "Sensors" in event[1]:
                    started, pending = True, event[1]["Sensors"]
            elif event[0] == "message":
                inbox.receive(event[1], event[2])
            else:
                print(f"robot {robot}'s agent: the plant left; exiting", file=sys.stderr)
                return 1
            if pending is None:
                continue
            messages = inbox.take_for(pending["tick"])
            if messages is None:
                continue
            t0 = time.perf_counter()
            sensors = sensors_of(robot, pending)
            try:
                out = law.step(sensors, [message_of(m) for m in messages])
            except Exception:
                return report("its Python law raised:\n" + traceback.format_exc().rstrip())
            torques, payload = out if isinstance(out, tuple) and len(out) == 2 else (out, [])
            frame = setup["info"]["model"].frame(sensors.q, sensors.qd)
            message = {
                "from": robot - 1,
                "sent_tick": sensors.tick,
                "pose": {
                    "rotation": numbers(frame["orientation"]),
                    "translation": numbers(frame["position"]),
                },
                "twist": numbers(frame["twist"]),
                "chi_valid_tick": sensors.tick,
                "payload": numbers(payload),
            }
            reply = {
                "tick": sensors.tick,
                "torques": numbers(torques),
                "counts": inbox.counts,
                "fingerprint": setup["fingerprint"],
                "step_us": (time.perf_counter() - t0) * 1e6,
            }
            # The message first, then the reply: the plant's next tick finds it on its way.
            message_pub.put(json.dumps(message))
            reply_pub.put(json.dumps(reply))
            if log_file:
                heard = [[m["from"] + 1, m["sent_tick"]] for m in messages]
                log_file.write(json.dumps({"tick": sensors.tick, "inbox": heard, "torques": reply["torques"]}) + "\n")
            pending = None
    finally:
        if log_file:
            log_file.close()
        token.undeclare()
        for s in subscribers:
            s.undeclare()
        session.close()


def law_from(spec: Optional[str]) -> Any:
    """``module:Class`` (importable from the current directory or PYTHONPATH), built with no
    arguments; the hold law above by default."""
    if not spec:
        return HoldStill()
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)()


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scene")
    p.add_argument("--robot", type=int, required=True, help="1-based")
    p.add_argument("--run-id", default="comanip")
    p.add_argument("--connect", action="append", help="the plant's endpoint(s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="the plant's --set overrides, as they are")
    p.add_argument("--law", help="module:Class of the law (default: the hold law)")
    p.add_argument("--wait-plant-s", type=float, default=300.0)
    p.add_argument("--plant-timeout-s", type=float, default=10.0)
    p.add_argument("--log", help="a JSON line per tick: its inbox (sender, sent tick), torques")
    a = p.parse_args(argv)
    sys.path.insert(0, ".")
    return serve(
        law_from(a.law),
        a.scene,
        a.robot,
        run_id=a.run_id,
        connect=a.connect or ["tcp/127.0.0.1:7447"],
        set=a.set,
        wait_plant_s=a.wait_plant_s,
        plant_timeout_s=a.plant_timeout_s,
        log=a.log,
    )


if __name__ == "__main__":
    sys.exit(main())
