"""Typed stubs of the native module `lbic._native` (crates/lbic-py). Use the package `lbic`:
it wraps these in dataclasses and dicts."""

from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

class LbicError(Exception):
    """An error of the lbic library; its message is the library's whole context chain."""

_F64 = npt.NDArray[np.float64]
_Observation = Tuple[int, _F64, Optional[_F64], Optional[_F64]]
_Callback = Optional[Callable[[str, str, int, str], Any]]

class Plant:
    @staticmethod
    def sim(seed: int) -> "Plant": ...
    @staticmethod
    def transfer_function(set: str, seed: int = 0, noise_std_rad: Optional[List[float]] = None) -> "Plant": ...
    def reset(self) -> _Observation: ...
    def step(self, u: _F64) -> _Observation: ...
    def run(self, u: _F64) -> Dict[str, np.ndarray]: ...
    def rest_q_rad(self) -> List[float]: ...
    def stats(self) -> Dict[str, Any]: ...
    def name(self) -> str: ...

def transfer_functions(set: str) -> str: ...
def plan(target: List[float], t_hit: float, speed: Optional[float] = None, config: Optional[str] = None) -> Dict[str, Any]: ...
def sysid(
    out: str, plant: str = "sim", seed: int = 0, config: Optional[str] = None, quick: bool = False, progress: _Callback = None
) -> str: ...
def ilc(
    out: str,
    plant: str = "sim",
    nominal: str = "sysid",
    seed: int = 0,
    references: Optional[int] = None,
    iterations: Optional[int] = None,
    source: Optional[str] = None,
    labels: Optional[str] = None,
    data: Optional[str] = None,
    jobs: int = 0,
    progress: _Callback = None,
) -> str: ...
def train(
    data: str,
    out: str,
    seed: int = 0,
    kernel_heights: Optional[List[int]] = None,
    losses: Optional[List[str]] = None,
    learning_rates: Optional[List[float]] = None,
    lr_decays: Optional[List[float]] = None,
    epochs: Optional[int] = None,
    patience: Optional[int] = None,
    batch_references: Optional[int] = None,
    synthetic: bool = False,
    progress: _Callback = None,
) -> str: ...
def evaluate(data: str, policy: str, out: str, plant: Optional[str] = None, progress: _Callback = None) -> str: ...
def intercept(
    out: str,
    policy: Optional[str] = None,
    trials: int = 1,
    seed: int = 0,
    realtime: bool = False,
    feedforward: str = "cnn",
    launcher: str = "fixed",
    plant: str = "sim",
    fig_trial: Optional[int] = None,
    fresh: bool = False,
    round: Optional[str] = None,
    shm: Optional[str] = None,
    shm_keep: bool = False,
    progress: _Callback = None,
    scene: Optional[str] = None,
) -> str: ...
def reproduce(
    out: str,
    seed: int = 0,
    quick: bool = False,
    trials: Optional[int] = None,
    realtime_rounds: Optional[int] = None,
    source: str = "online",
    fresh: bool = False,
    progress: _Callback = None,
    scene: Optional[str] = None,
) -> str: ...

def simulate_ball(seed: int = 0, index: int = 0, launcher: str = "fixed", params: Optional[str] = None) -> Dict[str, Any]: ...

_F32 = npt.NDArray[np.float32]

class HysrEnv:
    def __init__(self, config: Optional[str] = None, seed: int = 0) -> None: ...
    def reset(self, seed: Optional[int] = None) -> _F32: ...
    def step(self, action: Any) -> Tuple[_F32, float, bool, bool, Optional[str]]: ...
    def observation_bounds(self) -> Tuple[_F32, _F32]: ...
    def config(self) -> str: ...
    def pressure_limits(self) -> str: ...

def hysr_reward(min_racket_m: Optional[float], min_target_m: Optional[float], c: float = 3.0, cap: float = -0.2) -> float: ...
def hysr_next_normalised(x: List[float], action: List[float], pressure_change_range: float = 900.0) -> List[float]: ...
def policy_feedforward(policy_dir: str, y_rel_rad: _F64) -> _F64: ...
