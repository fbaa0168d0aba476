"""Lists what a Rerun recording holds, with the Rerun SDK's own reader, for the test that
compares a live stream with the file written beside it (issue 30, item 8).

usage: python3 tests/read_rrd_entities.py RRD

Prints one JSON object: each entity path and the archetype components it holds, and the
number of `sim_time` rows of a few time series (the object's pose, robot 1's first signal).
Needs `pip install "rerun-sdk[datafusion]==0.36.3"`.
"""

import json
import sys

from rerun.experimental import RrdReader

store = RrdReader(sys.argv[1]).stream().collect()
schema = store.schema()
entities = {}
for column in schema.component_columns():
    entities.setdefault(column.entity_path, []).append(column.component)
rows = {}
for path in ["/world/object", "/plots/object/displacement_m"]:
    table = store.reader(index="sim_time", contents=path).to_arrow_table()
    rows[path] = table.num_rows
print(json.dumps({"entities": {k: sorted(v) for k, v in entities.items()}, "rows": rows}))
