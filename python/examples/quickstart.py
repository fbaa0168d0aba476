"""The Python page's example (docs/python.md), run by the tests.

usage: python quickstart.py [SCENE] [OUT_DIR]
A 2 s run of the paper's study with a plot from Run.metrics, then a seed sweep on Ray into a
pandas DataFrame.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files, no window
import matplotlib.pyplot as plt
import pandas as pd
import ray

import comanip

scene = Path(sys.argv[1] if len(sys.argv) > 1 else "scenes/paper.toml")
out = Path(sys.argv[2] if len(sys.argv) > 2 else "runs/quickstart")
out.mkdir(parents=True, exist_ok=True)

# One run, nothing written: the metrics come back as numpy arrays.
r = comanip.run(scene, duration=2.0, set={"record.rrd": False})
print(r)
m = r.metrics
t = m["time_s"]
fig, ax = plt.subplots(figsize=(7, 3))
for axis in "xy":
    ax.plot(t, m[f"plots/object/position/{axis}"], label=f"object {axis}")
    ax.plot(t, m[f"plots/leader/x_v/{axis}"], "--", label=f"x_v {axis}")
ax.set_xlabel("t [s]")
ax.set_ylabel("[m]")
ax.legend()
fig.tight_layout()
fig.savefig(out / "object_vs_x_v.png", dpi=100)
print("wrote", out / "object_vs_x_v.png")

# A seed sweep on Ray (a local cluster here; ray.init(address="ray://head:10001") for a real
# one), into a DataFrame.
ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
rows = comanip.sweep(
    scene,
    grid={"seed": [1, 2, 3, 4]},
    set={"duration_s": 1.0, "record.rrd": False, "record.metrics": False},
    backend="ray",
    out=out / "seeds",
    force=True,
)
ray.shutdown()
df = pd.DataFrame(rows).set_index("seed")
print(df[["status", "t_confidence_s", "internal_wrench_error_final_N"]])
assert (df["status"] == "completed").all()
