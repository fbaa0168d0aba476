"""Independent reader of a comanip recording, with the Rerun SDK's own reader.

usage: python3 tests/read_rrd.py RUN_DIR ENTITY [ENTITY ...]

For each `plots/...` entity, reads its scalar series from RUN_DIR/run.rrd and compares it,
sample by sample, with the column of the same name in RUN_DIR/metrics.csv (exact equality:
both hold the same f64). Also lists the `world/...` entities. Needs
`pip install "rerun-sdk[datafusion]==0.36.3"`. Exit code 0 when every series matches.
"""

import csv
import sys

import numpy as np
import pyarrow as pa
from rerun.experimental import RrdReader

run_dir, entities = sys.argv[1], sys.argv[2:]
store = RrdReader(f"{run_dir}/run.rrd").stream().collect()
paths = sorted(store.schema().entity_paths())
print("world entities:", [p for p in paths if p.startswith("/world")][:12], "...")
print("plots entities:", len([p for p in paths if p.startswith("/plots")]))

with open(f"{run_dir}/metrics.csv", newline="") as f:
    rows = list(csv.DictReader(f))
csv_t = np.array([float(r["time_s"]) for r in rows])

table = store.reader(index="sim_time", contents="/plots/**").to_arrow_table()
sim_s = table.column("sim_time").cast(pa.int64()).to_numpy() * 1e-9
bad = 0
for name in entities:
    col = table.column(f"/{name}:Scalars:scalars").to_pylist()
    got = [(t, v[0]) for t, v in zip(sim_s, col) if v is not None]
    got.sort()
    got_t = np.array([g[0] for g in got])
    got_v = np.array([g[1] for g in got])
    want_v = np.array([float(r[name]) for r in rows])
    # The .rrd also holds the initial state at t = 0; metrics.csv starts after the first tick.
    mask = got_t > 0.5e-3 * 1e-3
    got_t, got_v = got_t[mask], got_v[mask]
    same_t = len(got_t) == len(csv_t) and np.allclose(got_t, csv_t, rtol=0, atol=1e-9)
    same_v = len(got_v) == len(want_v) and np.array_equal(got_v, want_v)
    print(f"{name}: {len(got_v)} samples in .rrd, {len(want_v)} in metrics.csv, "
          f"times equal: {same_t}, values equal: {same_v}")
    if not (same_t and same_v):
        bad += 1
if not any(p.startswith("/world/robot_1/") for p in paths) or "/world/object" not in paths:
    print("missing 3D entities")
    bad += 1
sys.exit(1 if bad else 0)
