"""How fast a run with Python laws goes (issue 31, item 2): N = 3 robots of scenes/hold.toml,
each run by a Python joint PD law with gravity compensation (`comanip.run(…, agents=…)`).
Prints the real-time factor and µs per tick, best of `--repeat` runs; nothing is asserted.

    python python/benchmarks/python_law.py [--seconds 5] [--repeat 3]
"""

import argparse
import time
from pathlib import Path

import comanip

REPO = Path(__file__).resolve().parents[2]


class PD:
    """τ = K_p (q₀ − q) − K_d q̇ + ĝ(q), the scene's hold gains."""

    def setup(self, info):
        self.model = info["model"]
        self.q0 = info["q_initial"]
        self.kp = info["gains"]["hold_kp"]
        self.kd = info["gains"]["hold_kd"]

    def step(self, sensors, inbox):
        return self.kp * (self.q0 - sensors.q) - self.kd * sensors.qd + self.model.gravity(sensors.q)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=5.0, help="simulated time per run [s]")
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    scene = REPO / "scenes" / "hold.toml"
    for name, agents in [("built-in hold law", None), ("Python PD law", "python")]:
        best = float("inf")
        for _ in range(a.repeat):
            laws = None if agents is None else [PD() for _ in range(3)]
            t = time.perf_counter()
            r = comanip.run(scene, duration=a.seconds, agents=laws)
            best = min(best, time.perf_counter() - t)
            assert r.summary["status"] == "completed", r.summary["error"]
        ticks = round(a.seconds / 1e-3)
        print(
            f"N = 3, {name} on every robot: {a.seconds / best:.1f}x real time, "
            f"{best / ticks * 1e6:.0f} µs per tick (best of {a.repeat}, {a.seconds} s each)"
        )


if __name__ == "__main__":
    main()
