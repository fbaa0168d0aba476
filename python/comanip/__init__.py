"""comanip from Python: the same Rust engine as the ``comanip`` CLI.

A human operator co-manipulates one object with a team of mobile manipulators controlled in
a distributed way (Lippi & Marino, J. Intell. Robot. Syst. 2021). Scenes are the CLI's TOML
files; ``set`` overrides any key exactly like ``--set`` (same validation, same messages).

>>> import comanip
>>> r = comanip.run("scenes/paper.toml", duration=1.0)
>>> r.summary["status"], r.metrics["plots/object/position/x"][-1]

Runs release the GIL (Python threads simulate in parallel) and stop at the next tick on
Ctrl-C, their files closed, before ``KeyboardInterrupt`` is raised. ``sweep`` runs a grid on
this machine's cores (``backend="local"``) or as one Ray task per point (``backend="ray"``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _comanip
from ._comanip import Message, RobotModel, SceneError, Sensors

__all__ = [
    "SceneError",
    "Run",
    "Sensors",
    "Message",
    "RobotModel",
    "check",
    "run",
    "agent_setup",
    "message_lost",
    "sweep",
    "overrides",
    "__version__",
]
__version__ = _comanip.__version__

PathLike = Union[str, "os.PathLike[str]"]


def _toml_value(key: str, v: Any) -> str:
    """A Python value as the TOML text of ``--set key=<value>``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(key, x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(key, x)}" for k, x in v.items()) + " }"
    raise TypeError(
        f"set[{key!r}]: {type(v).__name__} is not a TOML value "
        "(use a number, a bool, a string, a list or a dict)"
    )


def overrides(set: Optional[Mapping[str, Any]] = None) -> List[str]:
    """``set`` as the CLI's ``--set key=value`` strings (values written as TOML)."""
    return [f"{k}={_toml_value(k, v)}" for k, v in (set or {}).items()]


def check(scene: PathLike, set: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Loads and validates a scene as ``comanip check`` does (every grasp reachable).

    Returns the resolved scene (every default filled in) as a dict; raises
    :class:`SceneError` with the CLI's message (file, key, what was expected).
    """
    return json.loads(_comanip.check(os.fspath(scene), overrides(set)))


class Run:
    """The result of :func:`run`.

    Attributes:
        summary: the ``summary.json`` keys (``status`` is ``completed``, ``interrupted`` or
            ``failed``; ``error`` says where and why).
        metrics: every ``metrics.csv`` column (``time_s`` and the ``plots/…`` signals) as a
            numpy float64 array, one value per tick, equal bit for bit to the CSV's.
        out: the output folder, or None when nothing was written.
    """

    def __init__(self, summary: Dict[str, Any], metrics: Dict[str, np.ndarray], out: Optional[Path]):
        self.summary = summary
        self.metrics = metrics
        self.out = out

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"<comanip.Run {s.get('scene')!r}: {s.get('status')}, {s.get('ticks')} ticks, "
            f"{len(self.metrics)} signals, out={str(self.out) if self.out else None}>"
        )


def run(
    scene: PathLike,
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[PathLike] = None,
    duration: Optional[float] = None,
    record: bool = True,
    force: bool = False,
    agents: Union[None, Mapping[int, Any], Sequence[Any]] = None,
) -> Run:
    """Runs a scene, like ``comanip run``.

    Args:
        scene: the scene file (TOML).
        set: overrides, ``{"team.n": 6, "graph.topology": "ring"}``.
        out: a folder for ``summary.json`` and, with ``record``, the scene's ``run.rrd`` and
            ``metrics.csv``; None writes nothing (the metrics are still returned).
        duration: overrides ``duration_s`` [s].
        record: with ``out``, write the recording and the CSV as the scene asks.
        force: replace the files of a non-empty ``out`` (else ``OSError``).
        agents: Python laws for some robots (docs/controllers.md, "Writing one in Python"):
            ``{robot: law}`` with robots numbered from 1, or a list with one entry per robot
            from robot 1 (None leaves that robot to the scene's ``team.law``). A law is an
            object with ``step(sensors, inbox)`` returning the robot's joint torques, or
            ``(torques, payload)``; its ``setup(info)``, if it has one, is called first.

    Raises :class:`SceneError` for a bad scene; a run that goes numerically wrong, or whose
    Python law raises or returns the wrong number of torques, returns with
    ``summary["status"] == "failed"`` and ``summary["error"]`` naming the robot and the tick.
    """
    o = overrides(set)
    if duration is not None:
        o.append(f"duration_s={_toml_value('duration', float(duration))}")
    out_dir = Path(out) if out is not None else None
    summary, names, columns = _comanip.run(
        os.fspath(scene),
        o,
        None if out_dir is None else os.fspath(out_dir),
        record,
        force,
        _agents(agents),
    )
    metrics = {n: np.frombuffer(c, dtype="<f8") for n, c in zip(names, columns)}
    return Run(json.loads(summary), metrics, out_dir)


def _agents(agents: Union[None, Mapping[int, Any], Sequence[Any]]) -> Optional[Dict[int, Any]]:
    """``run``'s ``agents`` as {robot (1-based): law}, every law checked for a ``step``."""
    if agents is None:
        return None
    if isinstance(agents, Mapping):
        laws = dict(agents)
    elif isinstance(agents, Sequence) and not isinstance(agents, (str, bytes)):
        laws = {k + 1: law for k, law in enumerate(agents) if law is not None}
    else:
        raise TypeError(
            f"agents: expected a dict {{robot: law}} or a list of laws, found {type(agents).__name__}"
        )
    for robot, law in laws.items():
        if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)):
            raise TypeError(f"agents: robot {robot!r} is not a robot number (1, 2, …)")
        if not callable(getattr(law, "step", None)):
            raise TypeError(
                f"agents[{robot}]: a {type(law).__name__} has no step(sensors, inbox) method"
            )
    return {int(r): law for r, law in laws.items()}


def agent_setup(
    scene: PathLike,
    robot: int,
    law: Any,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
) -> Dict[str, Any]:
    """Builds robot ``robot``'s agent with ``law`` as a run of the scene builds it, for an
    agent process of its own that joins ``comanip run --agents external --wire json``
    (docs/deployment.md, "An agent in another language"; python/examples/zenoh_agent.py).

    ``law.setup(info)``, if it has one, is called with what it gets in process (its robot's
    model, gains, neighbours). ``set`` is a dict of overrides or the plant's ``--set
    KEY=VALUE`` strings as they are: the plant refuses an agent built from another scene.

    Returns what the process needs on the wire: ``fingerprint`` (every reply carries it),
    ``seed``, ``delay_ticks`` and ``loss_probability`` (the lock-step inbox rule, with
    :func:`message_lost`), ``neighbours`` (1-based, sorted) and ``info``.
    """
    if isinstance(set, Sequence) and not isinstance(set, (str, bytes)):
        o = list(set)
    else:
        o = overrides(set)  # type: ignore[arg-type]
    laws = _agents({robot: law})
    assert laws is not None
    seen: Dict[str, Any] = {}

    class _Probe:
        """Keeps the info the robot's law is built with, and passes it on."""

        def setup(self, info):
            seen.update(info)
            if callable(getattr(law, "setup", None)):
                law.setup(info)

        def step(self, sensors, inbox):  # never stepped: the agent is only built
            raise RuntimeError("agent_setup builds the agent, it does not run it")

    fingerprint, seed, delay_ticks, loss_probability = _comanip.build_agent(
        os.fspath(scene), o, int(robot), _Probe()
    )
    return {
        "fingerprint": fingerprint,
        "seed": seed,
        "delay_ticks": delay_ticks,
        "loss_probability": loss_probability,
        "neighbours": sorted(seen["neighbours"]),
        "info": seen,
    }


def message_lost(seed: int, sender: int, receiver: int, sent_tick: int, probability: float) -> bool:
    """Whether the message robot ``sender`` sends at ``sent_tick`` is lost on its way to robot
    ``receiver`` (1-based) at loss probability ``probability``: the same draw as the
    in-process bus and every agent (``seeds::message_lost``)."""
    return _comanip.message_lost(int(seed), int(sender), int(receiver), int(sent_tick), float(probability))


def _cell(v: str) -> Any:
    """A ``sweep.csv`` cell as a Python value: a number, a string, or None when empty."""
    if v == "":
        return None
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def _rows(table: List[List[str]]) -> List[Dict[str, Any]]:
    header, body = table[0], table[1:]
    return [{k: _cell(v) for k, v in zip(header, r)} for r in body]


def _ray_point(text: str, file: str, base_dir: str, o: List[str], d: str) -> str:
    from . import _comanip as core  # imported on the worker

    return core.run_point(text, file, base_dir, o, d)


def sweep(
    scene: PathLike,
    grid: Mapping[str, Sequence[Any]],
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[PathLike] = None,
    backend: str = "local",
    ray_address: Optional[str] = None,
    force: bool = False,
) -> List[Dict[str, Any]]:
    """Runs ``scene`` over the Cartesian product of ``grid``, like ``comanip sweep``.

    Every point is checked before any runs (a bad value raises :class:`SceneError`). Returns
    one dict per point in grid order: the same columns and values as the CLI's
    ``sweep.csv`` (also written into ``out``): the swept keys, ``status``, ``error``, then every
    number of the point's summary. A point that fails is a row with its status and error.

    Args:
        grid: ``{"gains.r_v": [0.1, 1, 10], "seed": [1, 2]}``.
        out: the sweep's folder (one sub-folder per point); None: a temporary folder, removed
            afterwards.
        backend: ``"local"`` (this machine's cores) or ``"ray"`` (one Ray task per point, one
            CPU each; the workers need this package and read the scene from its text, so a
            relative ``team.urdf`` must exist on them at the same path).
        ray_address: the Ray cluster (``"auto"``, ``"ray://host:10001"``); None joins the
            running one or starts a local one.
        force: replace the files of a non-empty ``out``.
    """
    keys = list(grid)
    axes = [(k, [_toml_value(k, v) for v in grid[k]]) for k in keys]
    return _sweep(scene, axes, overrides(set), out, backend, ray_address, force)


def _sweep(scene, axes, o, out, backend, ray_address, force) -> List[Dict[str, Any]]:
    """:func:`sweep` with the grid and the overrides already TOML text (as the CLI has them)."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', not {backend!r}")
    keys = [k for k, _ in axes]
    tmp = None
    if out is None:
        tmp = tempfile.mkdtemp(prefix="comanip-sweep-")
        out_dir = Path(tmp)
    else:
        out_dir = Path(out)
        _comanip.prepare_out_dir(os.fspath(out_dir), force)
    try:
        if backend == "local":
            table = _comanip.sweep_local(os.fspath(scene), axes, o, os.fspath(out_dir))
        else:
            points = _comanip.sweep_points(os.fspath(scene), axes, o, os.fspath(out_dir))
            table = _sweep_ray(Path(scene), keys, points, o, ray_address)
            (out_dir / "sweep.csv").write_text("".join(",".join(r) + "\n" for r in table))
        return _rows(table)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _sweep_ray(scene: Path, keys, points, o, ray_address) -> List[List[str]]:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("backend='ray' needs Ray: pip install 'comanip[ray]'") from e
    if not ray.is_initialized():
        ray.init(address=ray_address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1)(_ray_point)
    text = scene.read_text()
    file, base = os.fspath(scene), os.fspath(scene.parent)
    futures = [task.remote(text, file, base, o + list(p), os.fspath(d)) for p, d in points]
    results = []
    for (p, _), f in zip(points, futures):
        try:
            summary = ray.get(f)
        except Exception as e:  # a lost worker or a task error: the row says so
            summary = json.dumps({"status": "failed", "error": f"{type(e).__name__}: {e}"})
        results.append((list(p), summary))
    return _comanip.sweep_table(keys, results)
