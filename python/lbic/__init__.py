"""lbic from Python: learning-based iterative control of a PAM table-tennis arm.

The same library the ``lbic`` command line uses (Ma, Büchler, Schölkopf and Muehlebach,
2023), with NumPy arrays in and out:

- plants behind the library's plant seam: :class:`ArmSim` (the physical PAM arm
  simulator) and :class:`TfPlant` (the transfer-function plants of model sets A and B),
  with ``reset()``, ``step(u)`` and ``run(U)``;
- the transfer functions themselves (:func:`transfer_functions`);
- the interception planner (:func:`plan`);
- the ball world and its launcher (:func:`simulate_ball`: one seeded ball's launch, true
  flight with contacts, camera samples and apex);
- the lab's reinforcement-learning task as the Gymnasium environment
  ``lbic/HysrOneBall-v0`` (:mod:`lbic.envs`, registered on import when Gymnasium is
  installed);
- every pipeline stage: :func:`sysid`, :func:`ilc`, :func:`train`, :func:`evaluate`,
  :func:`intercept`, :func:`reproduce`, with keyword options mirroring the library's
  options structs, returning their outcome as a dict (the figures the stage also writes
  to its output folder's ``metrics.json`` / ``report.json``).

Units: angles rad (absolute unless named ``rel``), rates rad/s, commands and pressures in
the robot's pressure units, time in seconds (``t_ns``: integer nanoseconds), positions in
the world frame, m (ARCHITECTURE.md). Every error of the library is raised as
:class:`LbicError` with the library's full message.

Example::

    import numpy as np, lbic
    arm = lbic.ArmSim(seed=0)
    obs = arm.reset()
    obs = arm.step(np.array([500.0, 0.0, 0.0, 0.0]))
    print(obs.q_rad, obs.dq_radps, obs.pressures)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import LbicError

__all__ = [
    "LbicError",
    "Observation",
    "Plant",
    "ArmSim",
    "TfPlant",
    "TransferFunction",
    "transfer_functions",
    "Reference",
    "plan",
    "Ball",
    "simulate_ball",
    "Progress",
    "sysid",
    "ilc",
    "train",
    "evaluate",
    "intercept",
    "reproduce",
    "NUM_DOFS",
    "DT_S",
]

__version__: str = _native.__version__

#: Degrees of freedom of the arm (DoF0 yaw, DoF1 shoulder, DoF2 elbow, DoF3 racket roll).
NUM_DOFS = 4
#: Control period of every plant step, s.
DT_S = 0.01

PathLike = Union[str, "os.PathLike[str]"]


# ---------------------------------------------------------------------------------------
# Plants


@dataclass(frozen=True)
class Observation:
    """What a plant measures at the end of a step (or at reset)."""

    #: Time stamp, integer nanoseconds since the plant's reset.
    t_ns: int
    #: Absolute joint angles, rad, shape (4,).
    q_rad: np.ndarray
    #: Joint rates, rad/s, shape (4,), or None if the plant does not measure them.
    dq_radps: Optional[np.ndarray]
    #: Muscle pressures ``[agonist, antagonist]`` per DoF, pressure units, shape (4, 2),
    #: or None if the plant does not measure them.
    pressures: Optional[np.ndarray]

    @property
    def t_s(self) -> float:
        """Time stamp, s."""
        return self.t_ns * 1e-9


def _observation(raw: Any) -> Observation:
    t_ns, q, dq, p = raw
    return Observation(int(t_ns), q, dq, p)


def _command(u: Any) -> np.ndarray:
    a = np.ascontiguousarray(u, dtype=np.float64)
    if a.shape != (NUM_DOFS,):
        raise LbicError(f"u must have shape ({NUM_DOFS},) (one pressure difference per DoF), got {a.shape}")
    return a


class Plant:
    """A plant behind the library's seam: commands are pressure differences ``u`` (pressure
    units, one per DoF; ``p_ago = anchor_ago + u``, ``p_ant = anchor_ant - u``), applied for
    10 ms each. Out-of-range commands are clipped and counted; NaN/inf commands are refused
    with :class:`LbicError` and change nothing."""

    def __init__(self, native: Any) -> None:
        self._p = native

    def reset(self) -> Observation:
        """Back to the rest posture with the anchor pressures; the first observation (t = 0)."""
        return _observation(self._p.reset())

    def step(self, u: Any) -> Observation:
        """Applies ``u`` (array-like of 4 pressure differences) for one 10 ms period and
        returns the observation at its end."""
        return _observation(self._p.step(_command(u)))

    def run(self, u: Any) -> Dict[str, np.ndarray]:
        """Steps through the rows of ``u`` (shape (N, 4)); returns ``t_ns`` (N,), ``q_rad``
        (N, 4) and, where the plant measures them, ``dq_radps`` (N, 4) and ``pressures``
        (N, 4, 2). A refused row raises :class:`LbicError` naming it (earlier rows were
        applied)."""
        a = np.ascontiguousarray(u, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != NUM_DOFS:
            raise LbicError(f"u must have shape (N, {NUM_DOFS}), got {a.shape}")
        return dict(self._p.run(a))

    @property
    def rest_q_rad(self) -> np.ndarray:
        """Absolute joint angles of the rest posture, rad, shape (4,)."""
        return np.array(self._p.rest_q_rad())

    def stats(self) -> Dict[str, Any]:
        """Counters since construction: ``steps``, ``clipped`` (per DoF), ``refused``."""
        return dict(self._p.stats())

    @property
    def name(self) -> str:
        """A short human-readable name."""
        return str(self._p.name())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class ArmSim(Plant):
    """The physical PAM arm simulator (the pipeline's default plant). Its noise is seeded
    from ``seed`` exactly as the pipeline's plant of that master seed; it measures angles,
    rates and the eight muscle pressures."""

    def __init__(self, seed: int = 0) -> None:
        super().__init__(_native.Plant.sim(int(seed)))


class TfPlant(Plant):
    """The transfer-function plant of model set ``"A"`` (the paper's identified model) or
    ``"B"``: four discrete transfer functions (100 Hz) around the rest posture, with white
    Gaussian output noise seeded from ``seed`` (``noise_std_rad``: 4 standard deviations,
    rad; default 1e-4 each; zeros give the noiseless model) and command clipping. It
    measures angles only."""

    def __init__(self, set: str = "A", seed: int = 0, noise_std_rad: Optional[Sequence[float]] = None) -> None:
        noise = None if noise_std_rad is None else [float(v) for v in noise_std_rad]
        super().__init__(_native.Plant.transfer_function(set, int(seed), noise))
        self.set = set

    @property
    def models(self) -> List["TransferFunction"]:
        """The four transfer functions, DoF0..DoF3."""
        return transfer_functions(self.set)


@dataclass(frozen=True)
class TransferFunction:
    """``Y(z) = z^-(1+delay) (b0 + b1 z^-1 + ...) / (1 + a1 z^-1 + ...) U(z)``, i.e.
    ``y_k = -a1 y_{k-1} - ... + b0 u_{k-1-delay} + b1 u_{k-2-delay} + ...``; ``y`` in rad and
    ``u`` in pressure units, both deviations from rest, sampled at 100 Hz."""

    #: Numerator ``[b0, b1, ...]`` (rad per pressure unit).
    num: np.ndarray
    #: Denominator ``[1, a1, ...]``.
    den: np.ndarray
    #: Input delay ``nd``, samples.
    delay: int


def transfer_functions(set: str = "A") -> List[TransferFunction]:
    """The transfer functions of model set ``"A"`` or ``"B"``, DoF0..DoF3."""
    return [
        TransferFunction(np.array(t["num"], dtype=float), np.array(t["den"], dtype=float), int(t["delay"]))
        for t in json.loads(_native.transfer_functions(set))
    ]


# ---------------------------------------------------------------------------------------
# Planner


@dataclass(frozen=True)
class Reference:
    """A joint reference of DoF0-2 on the grid ``t_k = k dt_s`` (N samples)."""

    #: Plan time, s, shape (N,).
    t_s: np.ndarray
    #: Absolute joint angles, rad, shape (N, 3).
    q_rad: np.ndarray
    #: Angles relative to rest, ``q - rest``, rad, shape (N, 3) (the ILC's ``y_des``).
    q_rel_rad: np.ndarray
    #: Joint rates, rad/s, shape (N, 3).
    dq_radps: np.ndarray
    #: Joint accelerations, rad/s^2, shape (N, 3).
    ddq_radps2: np.ndarray
    #: Cylinder coordinates ``[theta rad, eta m, xi m]`` of the end effector, shape (N, 3).
    cyl: np.ndarray
    #: Sample period, s.
    dt_s: float
    #: Rest posture of DoF0-2, rad, shape (3,).
    rest_q_rad: np.ndarray
    #: Interception time, s.
    t_hit_s: Optional[float]


def plan(
    target: Sequence[float],
    t_hit: float,
    *,
    speed: Optional[float] = None,
    config: Optional[Mapping[str, Any]] = None,
) -> Reference:
    """A penalised minimum-jerk interception reference: from rest to ``target`` (x, y, z in
    the world frame, m) at ``t_hit`` s with radial and vertical velocity zero and tangential
    velocity ``speed`` (m/s; default the configuration's 5 m/s), back to rest, sampled at
    100 Hz and checked against the joint ranges. ``config``: fields of the library's
    ``PlanConfig``. An unreachable target raises :class:`LbicError`."""
    t = [float(v) for v in target]
    if len(t) != 3:
        raise LbicError(f"target must hold three numbers x, y, z (m), got {len(t)}")
    d = _native.plan(t, float(t_hit), None if speed is None else float(speed), _config(config))
    return Reference(**d)


# ---------------------------------------------------------------------------------------
# The ball world


@dataclass(frozen=True)
class Ball:
    """One simulated ball: launch, true flight (1 ms), contacts, camera samples, apex."""

    #: Launch state at t = 0: ``{"p": [x, y, z] m, "v": m/s, "w": rad/s}``.
    launch: Dict[str, List[float]]
    #: Time of the true samples, s, shape (N,).
    t_s: np.ndarray
    #: True ball centre, m, shape (N, 3).
    p_m: np.ndarray
    #: True velocity, m/s, shape (N, 3).
    v_mps: np.ndarray
    #: Every contact: ``kind`` (table, net, floor), ``t_s``, ``p_m``, ``v_before_mps``, ``v_after_mps``.
    events: List[Dict[str, Any]]
    #: Camera samples: ``t_s`` (M,), ``available_s`` (M,), ``p_m`` (M, 3).
    measurements: Dict[str, np.ndarray]
    #: The first contact is the robot's half of the table.
    playable: bool
    #: The apex after the first bounce (``t_s``, ``p_m``, ``v_mps``), or None.
    apex: Optional[Dict[str, Any]]


def simulate_ball(
    seed: int = 0,
    index: int = 0,
    *,
    launcher: str = "fixed",
    params: Optional[Mapping[str, Any]] = None,
) -> Ball:
    """Ball ``index`` of the master seed ``seed`` from the simulated launcher (``"fixed"``:
    one setting with the recorded spread; ``"spread"``: re-aimed between shots), flying
    without racket with the lab's ball model, table bounce, net and floor: the ball that
    trial ``index`` of :func:`intercept` with that seed plays. ``params``: fields of the
    library's ``BallWorldParams`` (``launcher``, ``truth``, ``vision``) replacing the
    setting's."""
    d = _native.simulate_ball(int(seed), int(index), launcher, _config(params))
    return Ball(**d)


# ---------------------------------------------------------------------------------------
# Progress


class Progress:
    """A listener of a stage's progress; override what you need (every method does nothing).

    Tasks are named (``"sysid"``, ``"references"``, ``"ref 3"``, ...): a task begins with its
    total of units, advances with a short message and ends. ``stage`` is called by
    :func:`reproduce` with the stage's name, its index and ``"started"``,
    ``"done_earlier"`` or ``"finished <wall seconds>"``. Callbacks may come from worker
    threads (one at a time). An exception raised in a callback is raised by the stage
    function once the stage is over; later callbacks are skipped.
    """

    def begin(self, task: str, total: int) -> None:
        """Task ``task`` starts with ``total`` units of work."""

    def advance(self, task: str, done: int, message: str) -> None:
        """Task ``task`` has done ``done`` units; ``message`` says what it is at."""

    def end(self, task: str) -> None:
        """Task ``task`` is over."""

    def note(self, text: str) -> None:
        """A remark (a warning, a skipped candidate, a choice made)."""

    def stage(self, name: str, index: int, event: str) -> None:
        """A stage of :func:`reproduce` is at ``event``."""


ProgressLike = Union[Progress, Callable[[str, str, int, str], Any], None]


def _progress(p: ProgressLike) -> Optional[Callable[[str, str, int, str], Any]]:
    """The native callback ``(event, task, value, message)`` for a listener."""
    if p is None:
        return None
    if isinstance(p, Progress):

        def dispatch(event: str, task: str, value: int, message: str) -> None:
            if event == "begin":
                p.begin(task, value)
            elif event == "advance":
                p.advance(task, value, message)
            elif event == "end":
                p.end(task)
            elif event == "note":
                p.note(message)
            elif event == "stage":
                p.stage(task, value, message)

        return dispatch
    if callable(p):
        return p
    raise LbicError(f"progress must be an lbic.Progress or a callable, got {type(p).__name__}")


def _config(c: Optional[Mapping[str, Any]]) -> Optional[str]:
    return None if c is None else json.dumps(dict(c))


def _path(p: Optional[PathLike]) -> Optional[str]:
    return None if p is None else os.fspath(p)


# ---------------------------------------------------------------------------------------
# Pipeline stages


def sysid(
    out: PathLike,
    *,
    plant: str = "sim",
    seed: int = 0,
    config: Optional[Mapping[str, Any]] = None,
    quick: bool = False,
    progress: ProgressLike = None,
) -> Dict[str, Any]:
    """Multisine system identification of every DoF of ``plant`` (``"sim"``, ``"setA"``,
    ``"setB"``), written to ``out`` (model.json, frf.csv, report.json, config.json).
    ``config``: fields of ``SysidConfig``; ``quick``: 3 x 3 signals and periods (a smoke run).

    Returns ``plant``, ``robot_time_s``, ``steps``, ``deviation_from_set_a`` (per DoF:
    ``dof``, ``max_gain_dev_db``, ``max_phase_dev_deg``, ``band_hz``), ``models``
    (``{"dofs": [{"num", "den", "delay"}, ...]}``) and ``report`` (the FRFs)."""
    return json.loads(
        _native.sysid(os.fspath(out), plant, int(seed), _config(config), bool(quick), _progress(progress))
    )


def ilc(
    out: PathLike,
    *,
    plant: str = "sim",
    nominal: str = "sysid",
    seed: int = 0,
    references: Optional[int] = None,
    iterations: Optional[int] = None,
    source: Optional[str] = None,
    labels: Optional[Mapping[str, Any]] = None,
    data: Optional[PathLike] = None,
    jobs: int = 0,
    progress: ProgressLike = None,
) -> Dict[str, Any]:
    """The labelled data set: ``references`` references from p_ydes (``source``:
    ``"recorded"``, ``"launcher"`` or ``"online"``), ILC with a Kalman filter on each
    (``iterations`` trials) on ``plant`` with the nominal model ``nominal`` (``"sysid"``,
    ``"setA"``, ``"setB"`` or a model.json path), written to ``out`` (resumable).
    ``labels``: fields of ``LabelConfig``; ``jobs``: worker threads (0: one per core).

    Returns ``metrics`` (the folder's metrics.json), ``summaries`` (per reference) and
    ``iterations``."""
    return json.loads(
        _native.ilc(
            os.fspath(out),
            plant,
            nominal,
            int(seed),
            references,
            iterations,
            source,
            _config(labels),
            _path(data),
            int(jobs),
            _progress(progress),
        )
    )


def train(
    data: PathLike,
    out: PathLike,
    *,
    seed: int = 0,
    kernel_heights: Optional[Sequence[int]] = None,
    losses: Optional[Sequence[str]] = None,
    learning_rates: Optional[Sequence[float]] = None,
    lr_decays: Optional[Sequence[float]] = None,
    epochs: Optional[int] = None,
    patience: Optional[int] = None,
    batch_references: Optional[int] = None,
    synthetic: bool = False,
    progress: ProgressLike = None,
) -> Dict[str, Any]:
    """The three CNN feedforward networks on the data set ``data``, one candidate per
    combination of ``kernel_heights`` x ``losses`` (``"l1"``, ``"mse"``) x
    ``learning_rates`` x ``lr_decays`` (None: the paper's grid), the best on validation
    written to ``out`` (policy.safetensors, policy.json, selection.json, history.csv).

    Returns ``candidates``, ``chosen`` (index), ``history`` (per epoch), ``skipped``,
    ``windows`` and ``synthetic``."""
    return json.loads(
        _native.train(
            os.fspath(data),
            os.fspath(out),
            int(seed),
            None if kernel_heights is None else [int(v) for v in kernel_heights],
            None if losses is None else [str(v) for v in losses],
            None if learning_rates is None else [float(v) for v in learning_rates],
            None if lr_decays is None else [float(v) for v in lr_decays],
            epochs,
            patience,
            batch_references,
            bool(synthetic),
            _progress(progress),
        )
    )


def evaluate(
    data: PathLike,
    policy: PathLike,
    out: PathLike,
    *,
    plant: Optional[str] = None,
    progress: ProgressLike = None,
) -> Dict[str, Any]:
    """Eq. (8) errors of ILC, feedforward only and LBIC (feedforward + PID) on every
    reference of ``data`` with the policy in ``policy``, on ``plant`` (default: the data
    set's). Returns the stage's metrics (``ff_train_m``, ``lbic_validation_m``, ...,
    ``per_reference``)."""
    return json.loads(
        _native.evaluate(os.fspath(data), os.fspath(policy), os.fspath(out), plant, _progress(progress))
    )


def intercept(
    out: PathLike,
    *,
    policy: Optional[PathLike] = None,
    trials: int = 1,
    seed: int = 0,
    realtime: bool = False,
    feedforward: str = "cnn",
    launcher: str = "fixed",
    plant: str = "sim",
    fig_trial: Optional[int] = None,
    fresh: bool = False,
    round: Optional[Mapping[str, Any]] = None,
    shm: Optional[str] = None,
    shm_keep: bool = False,
    progress: ProgressLike = None,
    scene: Optional[Mapping[str, Any]] = None,
) -> Dict[str, Any]:
    """``trials`` consecutive launcher balls through the online loop (``feedforward``:
    ``"cnn"`` with ``policy``, ``"inverse"`` or ``"zero"``; ``launcher``: ``"fixed"`` or
    ``"spread"``; ``realtime``: one thread per component on wall-clock deadlines; ``shm``:
    the loop's slots in /dev/shm/NAME), written to ``out`` (resumable unless ``fresh``).
    ``round``: fields of ``RoundConfig``; ``scene``: fields of the scene (``arm``,
    ``table``, ``flight``, ``launcher``; docs/scene.md), e.g.
    ``{"arm": {"racket_roll_rad": 0.08}}``.

    Returns ``metrics`` (``trials``, ``intercepted``, ``returned``, ``mean_distance_m``,
    ...), ``rows`` (per trial) and ``config``."""
    return json.loads(
        _native.intercept(
            os.fspath(out),
            _path(policy),
            int(trials),
            int(seed),
            bool(realtime),
            feedforward,
            launcher,
            plant,
            fig_trial,
            bool(fresh),
            _config(round),
            shm,
            bool(shm_keep),
            _progress(progress),
            _config(scene),
        )
    )


def reproduce(
    out: PathLike,
    *,
    seed: int = 0,
    quick: bool = False,
    trials: Optional[int] = None,
    realtime_rounds: Optional[int] = None,
    source: str = "online",
    fresh: bool = False,
    progress: ProgressLike = None,
    scene: Optional[Mapping[str, Any]] = None,
) -> Dict[str, Any]:
    """The whole reproduction (sysid, ilc, policy, evaluate, intercept, realtime), one
    sub-folder of ``out`` per stage, resumable unless ``fresh``; ``quick``: small counts
    everywhere (a smoke run). Writes out/metrics.json and out/report.html; the CLI's PNG
    figures are not drawn here (the report then has none).

    Returns ``metrics`` (out/metrics.json: every stage's metrics, robot time, stage times)
    and ``settings``."""
    return json.loads(
        _native.reproduce(
            os.fspath(out),
            int(seed),
            bool(quick),
            trials,
            realtime_rounds,
            source,
            bool(fresh),
            _progress(progress),
            _config(scene),
        )
    )


# ---------------------------------------------------------------------------------------
# Gymnasium (optional)

try:
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - Gymnasium is optional
    pass
else:
    from .envs import register_envs as _register_envs

    _register_envs()
