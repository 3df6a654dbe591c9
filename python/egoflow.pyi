"""Type stubs for the egoflow extension module."""
from typing import Any, Dict, List, Optional
import numpy as np
import numpy.typing as npt

__version__: str

class FormatError(ValueError): ...
class SourceError(ValueError): ...
class RecordingCutWarning(UserWarning):
    """replay() and read_recording() read a recording cut at its end as far as its files agree."""

# The keyword options of replay() and EgoMotionEstimator are egoflow.estimator_options()
# (the table egoflow replay's flags and egoflow.yaml's keys are made from; a test checks this stub
# against it). Defaults shown as ... are the table's.
def replay(path: str, source: str = "vectors", *, model: str = "se2", single_precision: bool = False,
           fixed_height_m: float = 0.0, range_min_m: float = 0.3, range_max_m: float = 5.0,
           dequantise: bool = True, vector_sigma_px: float = 0.25, learn_vector_sigma: bool = True,
           ground_tilt: bool = True, slope_sigma_deg: float = ..., plain_fit_guard: bool = True,
           stationary: bool = True, yaw_sigma_floor_rad: float = 0.0,
           gyro_bias_dps: npt.ArrayLike = ..., gyro_bias_sigma_dps: float = ...,
           gyro_time_offset_s: float = 0.0, camera_R_gyro: npt.ArrayLike = ...,
           vision_scale_sigma: float = ..., vision_coupling_sigma_s: float = ...,
           heading_correction: bool = True,
           use_gyro: bool = True, use_attitude: bool = True) -> Dict[str, np.ndarray]:
    """The estimate CSV's columns as 1-D arrays (status: str array, valid: bool array)."""
def score(path: str, estimates: Dict[str, np.ndarray]) -> Dict[str, float]: ...
def fit_field_se2(cur_xy: npt.ArrayLike, prev_xy: npt.ArrayLike, weights: Optional[npt.ArrayLike] = None,
                  max_error_px: float = 2.0, confidence: float = 0.999, max_iterations: int = 2000,
                  seed: int = ...) -> Dict[str, Any]: ...
def fit_field_sim2(cur_xy: npt.ArrayLike, prev_xy: npt.ArrayLike, weights: Optional[npt.ArrayLike] = None,
                   max_error_px: float = 2.0, confidence: float = 0.999, max_iterations: int = 2000,
                   seed: int = ...) -> Dict[str, Any]: ...
def read_recording(path: str) -> Dict[str, Any]: ...
def estimator_options() -> List[Dict[str, Any]]:
    """The estimator's options (name, unit, help, default, replay_only): replay()'s and EgoMotionEstimator's keywords."""
def to_pandas(columns: Dict[str, np.ndarray]) -> Any:
    """replay()'s columns as a pandas.DataFrame (ImportError without pandas)."""

raspivid_dtype: np.dtype
"""One raspivid -x record: {x: int8, y: int8, sad: uint16}; a frame is (rows, cols + 1) of them."""

class Camera:
    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float
    k2: float
    p1: float
    p2: float
    k3: float
    fps: float
    def __init__(self, width_px: int, height_px: int, fx: float, fy: float, cx: float, cy: float,
                 fps: float = 0.0) -> None: ...
    @staticmethod
    def from_yaml(path: str) -> "Camera":
        """An OpenCV-style camera.yaml; FormatError names the file and line."""

class EgoMotionEstimator:
    """The estimator frame by frame (the code replay() runs): sensors in time order, update() per frame."""
    def __init__(self, camera: Camera, *, model: str = "se2", single_precision: bool = False,
                 fixed_height_m: float = 0.0, range_min_m: float = 0.3, range_max_m: float = 5.0,
                 dequantise: bool = True, vector_sigma_px: float = 0.25, learn_vector_sigma: bool = True,
                 ground_tilt: bool = True, slope_sigma_deg: float = ..., plain_fit_guard: bool = True,
                 stationary: bool = True, yaw_sigma_floor_rad: float = 0.0,
                 gyro_bias_dps: npt.ArrayLike = ..., gyro_bias_sigma_dps: float = ...,
                 gyro_time_offset_s: float = 0.0, camera_R_gyro: npt.ArrayLike = ...,
                 vision_scale_sigma: float = ..., vision_coupling_sigma_s: float = ...,
                 heading_correction: bool = True) -> None: ...
    def add_gyro(self, t_s: npt.ArrayLike, wx_rps: npt.ArrayLike, wy_rps: npt.ArrayLike,
                 wz_rps: npt.ArrayLike) -> int: ...
    def add_range(self, t_s: npt.ArrayLike, range_m: npt.ArrayLike) -> int: ...
    def add_attitude(self, t_s: npt.ArrayLike, roll_rad: npt.ArrayLike, pitch_rad: npt.ArrayLike) -> int: ...
    def update(self, t_s: float, field: Optional[np.ndarray] = None, reason: str = "no_consensus") -> Dict[str, Any]:
        """field: (rows, cols + 1) of raspivid_dtype, or its bytes as uint8; None: a frame without vectors."""
    def update_vectors(self, t_s: float, centre_xy: npt.ArrayLike, displacement_xy: npt.ArrayLike,
                       weights: Optional[npt.ArrayLike] = None,
                       size_px: Optional[npt.ArrayLike] = None) -> Dict[str, Any]: ...
    def reset(self) -> None: ...
    @property
    def single_precision(self) -> bool: ...
    @property
    def camera(self) -> Camera: ...

class BlockMatcher:
    """SAD block matching of two 2-D uint8 images (only in builds with the opencv component)."""
    def __init__(self, block_px: int = 16, search_range_px: int = 64, max_vector_sigma_px: float = 0.1,
                 refine_iterations: int = 4) -> None: ...
    def match(self, prev: np.ndarray, curr: np.ndarray) -> Dict[str, Any]: ...
    def reset(self) -> None: ...
