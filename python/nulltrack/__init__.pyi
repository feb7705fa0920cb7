# Type stubs for editors: the API of nulltrack's native module.
import os
import pathlib
from typing import Any, Callable, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

class Error(Exception):
    """A bad scene, file, grid or parameter; the message names it, as the CLI's does."""

# What `progress` is called with after each pass ("pass" is 1-based, of "passes").
Progress = TypedDict(
    "Progress", {"pass": int, "passes": int, "spp": int, "seconds": float, "samples_per_second": float}
)

Overrides = dict[str, Any]  # a dict (not any Mapping): key paths to values
PathLike = Union[str, "os.PathLike[str]"]

class Scene:
    def __init__(
        self,
        path: PathLike,
        *,
        overrides: Optional[Overrides] = None,
        grid: Optional[str] = None,
        up: Optional[str] = None,
        motion_blur: bool = False,
    ) -> None:
        """A scene file (.toml), or a .vdb framed and lit as `nulltrack render FILE.vdb` does
        (`grid`, `up` ("y" or "z") and `motion_blur` are its flags)."""
    @staticmethod
    def from_dict(
        table: dict[str, Any], *, path: PathLike = "scene.toml", overrides: Optional[Overrides] = None
    ) -> "Scene":
        """A scene laid out as a scene file's tables; relative files start from path's directory."""
    def with_overrides(self, overrides: Overrides) -> "Scene": ...
    def at_frame(self, frame: int) -> "Scene": ...
    def to_toml(self) -> str: ...
    @property
    def path(self) -> pathlib.Path: ...
    @property
    def framing(self) -> Optional[str]:
        """For a bare .vdb: what was chosen (grids, up axis, emission), in a sentence."""
    @property
    def resolution(self) -> Tuple[int, int]: ...
    @property
    def spp(self) -> int: ...

class Render:
    @property
    def image(self) -> npt.NDArray[np.float32]:
        """(height, width, 3) linear Rec.709 radiance."""
    @property
    def variance(self) -> Optional[npt.NDArray[np.float32]]:
        """(height, width, 3): the variance of each pixel's mean."""
    @property
    def layers(self) -> dict[str, npt.NDArray[np.float32]]:
        """"A" and "depth" (height, width); light layers and "albedo" (height, width, 3)."""
    @property
    def spp(self) -> int: ...
    @property
    def passes(self) -> list[Tuple[int, int]]: ...
    @property
    def seconds(self) -> float: ...
    @property
    def interrupted(self) -> bool: ...
    @property
    def path(self) -> Optional[pathlib.Path]: ...
    @property
    def attributes(self) -> list[Tuple[str, str]]: ...
    def save(self, path: PathLike, *, png: bool = False, partial: bool = True, exposure: float = 0.0) -> None: ...

def render(
    scene: Union[Scene, PathLike, dict[str, Any]],
    *,
    spp: Optional[int] = None,
    pass_spp: Optional[int] = None,
    seed: Optional[int] = None,
    max_depth: Optional[int] = None,
    resolution: Optional[Tuple[int, int]] = None,
    overrides: Optional[Overrides] = None,
    threads: Optional[int] = None,
    passes: Optional[Tuple[int, int]] = None,
    part: Optional[Tuple[int, int]] = None,
    resume: Optional[PathLike] = None,
    output: Optional[PathLike] = None,
    png: bool = False,
    partial: bool = True,
    write_every: Optional[int] = None,
    display_server: Optional[str] = None,
    progress: Optional[Callable[[Progress], Any]] = None,
) -> Render:
    """Renders; writes nothing unless `output` is given (then the EXR, its partial render
    and, if `png`, a preview, as the CLI does)."""

def merge(
    parts: Sequence[PathLike],
    *,
    output: Optional[PathLike] = None,
    majorant_out: Optional[PathLike] = None,
    png: bool = False,
    partial: bool = True,
) -> Render: ...
def learn(
    scene: Union[Scene, PathLike, dict[str, Any]],
    output: PathLike,
    *,
    passes: int = 8,
    resolution: Optional[Tuple[int, int]] = None,
    overrides: Optional[Overrides] = None,
) -> None: ...
