"""Type stubs of the Rust core (`python/src/lib.rs`); the API is in `comanip/__init__.py`."""

from os import PathLike
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_Array = npt.NDArray[np.float64]

_Path = Union[str, PathLike[str]]

__version__: str

class SceneError(ValueError):
    """A scene that does not load or validate; the message names the file, the key and what
    was expected, as the CLI's does."""

def check(scene: _Path, overrides: List[str]) -> str:
    """The resolved scene as JSON; raises SceneError."""

def run(
    scene: _Path,
    overrides: List[str],
    out: Optional[_Path] = None,
    record: bool = True,
    force: bool = False,
    agents: Optional[Dict[int, Any]] = None,
) -> Tuple[str, List[str], List[bytes]]:
    """(summary JSON, metrics column names, each column as little-endian f64 bytes)."""

def build_agent(
    scene: _Path, overrides: List[str], robot: int, law: Any
) -> Tuple[int, int, int, float]:
    """Builds the robot's agent with `law` (its `setup(info)` called): (the scene's
    fingerprint, seed, graph delay [ticks], loss probability)."""

def message_lost(seed: int, sender: int, receiver: int, sent_tick: int, p: float) -> bool:
    """The bus's loss draw (robots 1-based)."""

def prepare_out_dir(dir: _Path, force: bool) -> None:
    """Refuses a non-empty `dir` unless `force` (OSError); creates it otherwise."""

def sweep_points(
    scene: _Path, grid: List[Tuple[str, List[str]]], overrides: List[str], out: _Path
) -> List[Tuple[List[str], str]]:
    """Every point checked: (its overrides, its output folder)."""

def sweep_local(
    scene: _Path, grid: List[Tuple[str, List[str]]], overrides: List[str], out: _Path
) -> List[List[str]]:
    """The whole sweep on this machine's cores; sweep.csv's rows, header first."""

def run_point(
    text: str, file: str, base_dir: _Path, overrides: List[str], dir: _Path
) -> str:
    """One point from the scene's text; its summary JSON."""

def sweep_table(keys: List[str], results: List[Tuple[List[str], str]]) -> List[List[str]]:
    """sweep.csv's rows, header first, from (point overrides, summary JSON)."""

class Sensors:
    """A robot's own sensors at a tick (a Python law's `step` gets one)."""

    robot: int
    tick: int
    time_s: float
    q: _Array
    qd: _Array
    grasp_wrench: _Array

class Message:
    """One message from a graph neighbour, as it was sent."""

    sender: int
    sent_tick: int
    position: _Array
    orientation: _Array
    twist: _Array
    human_wrench: Optional[_Array]
    consensus_first_stage: Optional[_Array]
    chi_v: Optional[_Array]
    chi_valid_tick: int
    payload: _Array

class RobotModel:
    """A robot's own URDF where it stands: gravity and the frame Σ_h through its chain."""

    def gravity(self, q: _Array) -> _Array: ...
    def frame(self, q: _Array, qd: _Array) -> Dict[str, _Array]: ...
