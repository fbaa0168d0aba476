"""Reads the 3D part of a comanip recording with the Rerun SDK's own reader, for the test
that checks every visual against the model's forward kinematics (issue 17).

usage: python3 tests/read_rrd_poses.py RUN_DIR SAMPLES

Prints one JSON object: for SAMPLES frames spread over the run, the time [s], each robot's
recorded joint positions (`state/robot_i/joint_positions`, f64) and the world pose of each
link entity (`world/robot_i/<link>`, as recorded); and once, each visual's parent entity, its
static local pose, the archetypes it holds (Boxes3D, Asset3D, ...) and a mesh's scale. Poses are [tx, ty, tz, qx, qy, qz, qw]. Needs
`pip install "rerun-sdk[datafusion]==0.36.3"`.
"""

import json
import sys

import numpy as np
import pyarrow as pa
from rerun.experimental import RrdReader

run_dir, samples = sys.argv[1], int(sys.argv[2])
store = RrdReader(f"{run_dir}/run.rrd").stream().collect()
paths = sorted(store.schema().entity_paths())
robots = sorted({p.split("/")[2] for p in paths if p.startswith("/world/robot_")})

state = store.reader(index="sim_time", contents="/state/**").to_arrow_table()
state_ns = state.column("sim_time").cast(pa.int64()).to_numpy()
picks = np.unique(np.linspace(0, len(state_ns) - 1, samples).round().astype(int))

out = {"frames": [], "visuals": {}}
for r in robots:
    table = store.reader(index="sim_time", contents=f"/world/{r}/**").to_arrow_table()
    t_ns = table.column("sim_time").cast(pa.int64()).to_numpy()
    cols = table.column_names
    links = [c.split(":")[0] for c in cols if c.endswith(":Transform3D:translation")]
    for e in links:
        if "/visual_" in e:
            # static: the same value in every row; take the first non-null
            tr = next(v for v in table.column(f"{e}:Transform3D:translation").to_pylist() if v)
            qu = next(v for v in table.column(f"{e}:Transform3D:quaternion").to_pylist() if v)
            # what the entity draws: the archetypes with a column under it, and a mesh's scale
            kinds = sorted({c.split(":")[1] for c in cols if c.startswith(f"{e}:")} - {"Transform3D"})
            scale = None
            if f"{e}:Transform3D:scale" in cols:
                scale = next((v for v in table.column(f"{e}:Transform3D:scale").to_pylist() if v), None)
            out["visuals"][e] = {
                "parent": e.rsplit("/", 1)[0],
                "pose": tr[0] + qu[0],
                "kinds": kinds,
                "scale": scale[0] if scale else None,
            }
    q = state.column(f"/state/{r}/joint_positions:Scalars:scalars").to_pylist()
    for k in picks:
        row = int(np.nonzero(t_ns == state_ns[k])[0][0])
        frame = {
            "robot": r,
            "time_s": float(state_ns[k]) * 1e-9,
            "q": q[k],
            "links": {},
        }
        for e in links:
            if "/visual_" in e or e.endswith("/root"):
                continue
            tr = table.column(f"{e}:Transform3D:translation").to_pylist()[row]
            qu = table.column(f"{e}:Transform3D:quaternion").to_pylist()[row]
            frame["links"][e.rsplit("/", 1)[1]] = tr[0] + qu[0]
        out["frames"].append(frame)
    root = next(v for v in table.column(f"/world/{r}/root:Transform3D:translation").to_pylist() if v)
    out.setdefault("roots", {})[r] = root[0]
print(json.dumps(out))
