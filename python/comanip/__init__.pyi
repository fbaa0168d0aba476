from os import PathLike
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

from ._comanip import Message as Message
from ._comanip import RobotModel as RobotModel
from ._comanip import SceneError as SceneError
from ._comanip import Sensors as Sensors

__version__: str
_PathLike = Union[str, PathLike[str]]

class Run:
    summary: Dict[str, Any]
    metrics: Dict[str, npt.NDArray[np.float64]]
    out: Optional[Path]

def overrides(set: Optional[Mapping[str, Any]] = None) -> List[str]: ...
def check(scene: _PathLike, set: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]: ...
def run(
    scene: _PathLike,
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[_PathLike] = None,
    duration: Optional[float] = None,
    record: bool = True,
    force: bool = False,
    agents: Union[None, Mapping[int, Any], Sequence[Any]] = None,
) -> Run: ...
def agent_setup(
    scene: _PathLike,
    robot: int,
    law: Any,
    set: Union[None, Mapping[str, Any], Sequence[str]] = None,
) -> Dict[str, Any]: ...
def message_lost(
    seed: int, sender: int, receiver: int, sent_tick: int, probability: float
) -> bool: ...
def sweep(
    scene: _PathLike,
    grid: Mapping[str, Sequence[Any]],
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[_PathLike] = None,
    backend: str = "local",
    ray_address: Optional[str] = None,
    force: bool = False,
) -> List[Dict[str, Any]]: ...
