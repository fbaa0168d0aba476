"""``python -m comanip sweep …``: the CLI's sweep, with ``--backend ray``.

The Rust CLI's ``comanip sweep … --backend ray`` runs this (Ray is driven from Python, where
it lives; the Rust binary does not embed an interpreter). The arguments are the CLI's:
``--set-grid key=v1,v2,…`` (or ``key=v1;v2;…`` for arrays), ``--set key=value``, ``--out``,
``--force``, ``--backend local|ray``, ``--ray-address ADDR``.
"""

import argparse
import sys
from pathlib import Path

from . import SceneError, _sweep


def _grid_axis(s: str):
    key, sep, vals = s.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(
            f"--set-grid expects key=v1,v2,… or key=v1;v2;… (e.g. gains.r_v=0.1,1,10), found {s!r}"
        )
    split = ";" if ";" in vals else ","
    values = [v.strip() for v in vals.split(split) if v.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"--set-grid {key}: no values")
    return key.strip(), values


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m comanip")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sweep", help="a scene over a grid of overrides (sweep.csv)")
    s.add_argument("scene", type=Path)
    s.add_argument("--set-grid", action="append", type=_grid_axis, default=[], required=True)
    s.add_argument("--set", action="append", default=[])
    s.add_argument("--out", type=Path)
    s.add_argument("--force", action="store_true")
    s.add_argument("--backend", choices=["local", "ray"], default="local")
    s.add_argument("--ray-address")
    a = p.parse_args(argv)
    out = a.out
    if out is None:
        from . import check

        out = Path("runs") / f"{check(a.scene)['name']}-sweep"
    try:
        rows = _sweep(a.scene, a.set_grid, a.set, out, a.backend, a.ray_address, a.force)
    except (SceneError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"{len(rows)} points; table in {out / 'sweep.csv'}")
    failed = [r for r in rows if r.get("status") != "completed"]
    if failed:
        print(f"error: {len(failed)} of {len(rows)} points did not complete", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
