from os import PathLike
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

__version__: str

class Error(Exception):
    status: Optional[str]

class CompileError(Error):
    diagnostics: Sequence[str]

class RuntimeError(Error, __builtins__.RuntimeError): ...  # type: ignore[name-defined]

class Entry:
    name: str
    params: Sequence[Tuple[str, str]]
    result: str
    def __call__(self, *args: Any) -> Any: ...

class Program:
    target: str
    @property
    def warnings(self) -> str: ...
    def stats(self) -> Dict[str, Union[int, float]]: ...
    def reset_stats(self) -> None: ...
    def __getitem__(self, name: str) -> Entry: ...
    def __getattr__(self, name: str) -> Entry: ...

def compile(program: Union[str, bytes, PathLike], target: str = ..., *, name: Optional[str] = ...,
            types: Optional[Mapping[str, str]] = ..., no_fuse: bool = ..., debug: bool = ..., float64: bool = ...,
            threads: int = ..., pairwise: bool = ..., check_ops: str = ..., cache_dir: Optional[str] = ...,
            step_budget: int = ...) -> Program: ...

def transfer_function(tf: Any = ...) -> np.ndarray: ...
def render(volume: Any, method: str = ..., size: Tuple[int, int] = ..., *, spacing: Sequence[float] = ...,
           tf: Any = ..., value_range: Optional[Tuple[float, float]] = ..., azimuth: float = ...,
           elevation: float = ..., distance: float = ..., fov: float = ..., up: str = ..., step: float = ...,
           density: float = ..., background: Sequence[float] = ..., tiles: int = ...,
           brick: Union[int, str, None] = ...,
           target: str = ..., float64: bool = ...) -> np.ndarray: ...
