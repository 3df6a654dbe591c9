"""Type stubs for the egoflow extension module."""
from typing import Any, Dict, Optional
import numpy as np
import numpy.typing as npt

__version__: str

class FormatError(ValueError): ...
class SourceError(ValueError): ...

def replay(path: str, source: str = "vectors", single_precision: bool = False, use_gyro: bool = True,
           use_attitude: bool = True, fixed_height_m: float = 0.0) -> Dict[str, np.ndarray]:
    """The estimate CSV's columns as 1-D arrays (status: str array, valid: bool array)."""
def score(path: str, estimates: Dict[str, np.ndarray]) -> Dict[str, float]: ...
def fit_field_se2(cur_xy: npt.ArrayLike, prev_xy: npt.ArrayLike, weights: Optional[npt.ArrayLike] = None,
                  max_error_px: float = 2.0, confidence: float = 0.999, max_iterations: int = 2000,
                  seed: int = ...) -> Dict[str, Any]: ...
def fit_field_sim2(cur_xy: npt.ArrayLike, prev_xy: npt.ArrayLike, weights: Optional[npt.ArrayLike] = None,
                   max_error_px: float = 2.0, confidence: float = 0.999, max_iterations: int = 2000,
                   seed: int = ...) -> Dict[str, Any]: ...
def read_recording(path: str) -> Dict[str, Any]: ...
def to_pandas(columns: Dict[str, np.ndarray]) -> Any:
    """replay()'s columns as a pandas.DataFrame (ImportError without pandas)."""
