"""Type stubs of the Rust core (`python/src/lib.rs`); the API is in `comanip/__init__.py`."""

from os import PathLike
from typing import List, Optional, Tuple, Union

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
) -> Tuple[str, List[str], List[bytes]]:
    """(summary JSON, metrics column names, each column as little-endian f64 bytes)."""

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
