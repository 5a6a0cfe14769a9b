"""Type stubs of the dlo package (the extension module dlo._native, re-exported)."""

import os
from typing import Any, Callable, Literal, Sequence, TypedDict

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
EstimatorName = Literal["inverse-ls", "forward-ls", "rls", "broyden", "robust-ls"]

ESTIMATORS: list[str]
"""The estimators' names, in the library's order."""

class PlannerError(RuntimeError):
    """The planner failed (a budget, a stall, a forbidden contact, an estimator or plant failure).

    ``str(e)`` is the library's message; ``e.failure`` the failure as a dict
    (``kind``, ``message`` and the numbers behind it). Raised by ``Planner.run``
    (which also sets ``e.trace``) and ``Command.raise_for_failure``.
    """

    failure: dict[str, Any]
    trace: dict[str, Any]

class FitError(ValueError):
    """The samples do not determine a model: too few, rank-deficient, or a numerical failure."""

class FitReport(TypedDict):
    """How a fit went."""

    samples: int
    rank: int
    condition_number: float | None
    residual_rms: float | None
    recomputed_statistics: bool

class PlannerConfig:
    """The planner's configuration; every rule is checked when it is made (``ValueError``).

    goals: one ``(N_t, 3)`` array (or flat ``(3 N_t,)``) per desired cable
        configuration, in order; or one ``(goals, N_t, 3)`` array.
    thresholds: eps_i per goal, in eq. 2.13 units (mean squared point distance).
    initial_paths: paths of absolute gripper waypoints, each a ``(waypoints, m)``
        array or a list of waypoints, driven in order along straight lines.
    n_max: samples kept in the window; t_max: refit every t_max samples.
    sample_increment: the largest norm of one executed increment (one sample).
    step_bound: u of eq. 2.12, the largest norm of one control decision (keyword,
        required: a length has no unit-free default; the thesis uses 5 mm with
        sample_increment 0.05 mm).
    estimator, estimator_options: the estimator's name and its configuration's
        fields (e.g. ``{"rcond": 1e-6}``); unknown fields raise ``ValueError``.
    dof: gripper DOF m; inferred from the first waypoint (or dof_scales, limits,
        excitation) when not given.
    dof_scales: per-DOF scales of every norm; also given to the estimator unless its
        options set ``scales``.
    min_step: optional minimum decision norm.
    limits: per DOF, ``(min, max)`` bounds on the absolute configuration or ``None``.
    forbidden: obstacle ids the cable must never touch; goal_forbidden: per goal.
    max_samples_per_goal, max_samples_total: sample budgets (defaults 50 000, 500 000).
    stall, stall_window, stall_min_improvement: the stall test (on, 2000 samples, 0.01).
    excitation, half_cycles: per-DOF dither amplitudes (and half-cycle counts) of
        the initial motions.
    refit_on_zero_step: fit again before failing on a zero step (default True).
    tracker_std: the tracker's error per coordinate; above 0 the planner works on its
        shape estimate (outliers gated, hidden points predicted) instead of the raw
        points (default 0).
    trace: what ``Planner.trace()`` keeps: ``"full"`` (default), ``"off"``, or
        ``(samples, events)``, at least that many of the newest records and at most
        twice as many, for bounded memory on a long run.
    goal_test: when the goal is tested: ``"decisions"`` (before each control decision,
        Algorithm 2's, the default) or ``"every-sample"`` (after every sample too, so a
        decision stops where the cable enters the goal).
    """

    def __init__(
        self,
        goals: Sequence[ArrayLike] | ArrayLike,
        thresholds: Sequence[float] | ArrayLike,
        initial_paths: Sequence[Sequence[Sequence[float]] | ArrayLike],
        n_max: int,
        t_max: int,
        sample_increment: float,
        *,
        step_bound: float,
        estimator: EstimatorName | str = "inverse-ls",
        estimator_options: dict[str, Any] | None = None,
        dof: int | None = None,
        dof_scales: Sequence[float] | ArrayLike | None = None,
        min_step: float | None = None,
        limits: Sequence[tuple[float, float] | None] | None = None,
        forbidden: Sequence[int] | None = None,
        goal_forbidden: Sequence[Sequence[int]] | None = None,
        max_samples_per_goal: int | None = None,
        max_samples_total: int | None = None,
        stall: bool = True,
        stall_window: int | None = None,
        stall_min_improvement: float | None = None,
        excitation: Sequence[float] | ArrayLike | None = None,
        half_cycles: Sequence[int] | None = None,
        refit_on_zero_step: bool | None = None,
        tracker_std: float | None = None,
        trace: Literal["full", "off"] | tuple[int, int] | None = None,
        goal_test: Literal["decisions", "every-sample"] | None = None,
    ) -> None: ...
    @property
    def dof(self) -> int:
        """Gripper DOF m."""
    @property
    def n_tracking(self) -> int:
        """Tracking points N_t (d = 3 N_t)."""
    @property
    def n_goals(self) -> int:
        """The number of goals."""
    @property
    def estimator(self) -> str:
        """The estimator's name."""
    def to_dict(self) -> dict[str, Any]:
        """The configuration in the library's serde form: ``planner`` and ``estimator``."""

class Command:
    """What the planner answers to one observation."""

    @property
    def kind(self) -> Literal["move", "goal_reached", "done", "failed"]:
        """``"move"``: execute ``dr``; ``"goal_reached"``: step again; ``"done"``; ``"failed"``."""
    @property
    def dr(self) -> FloatArray | None:
        """The gripper increment, shape ``(m,)``, for ``"move"``."""
    @property
    def goal(self) -> int | None:
        """The goal tracked (``"move"``) or reached (``"goal_reached"``)."""
    @property
    def mse(self) -> float | None:
        """The observation's MSE to the current goal (for ``"goal_reached"``, the reached MSE)."""
    @property
    def message(self) -> str | None:
        """The failure's message, for ``"failed"``."""
    @property
    def failure(self) -> dict[str, Any] | None:
        """The failure as a dict (``kind``, ``message``, its numbers), for ``"failed"``."""
    def raise_for_failure(self) -> None:
        """Raises ``PlannerError`` if this command is ``"failed"``."""

class Planner:
    """Algorithms 1 and 2 of the thesis as a state machine: an observation in, a command out."""

    def __init__(self, config: PlannerConfig) -> None: ...
    def step(
        self,
        points: ArrayLike,
        r: ArrayLike,
        contacts: Sequence[int] | None = None,
        visible: Sequence[bool] | None = None,
    ) -> Command:
        """Takes in an observation and answers what to do next.

        points: the tracking points, ``(N_t, 3)`` (or flat ``(3 N_t,)``); r: the
        gripper configuration, ``(m,)``; contacts: the obstacle ids touched now, or
        ``None`` if not sensed. A wrong shape raises ``ValueError`` and leaves the
        planner as it was; a non-finite value fails the run (``kind == "failed"``).
        visible: one flag per tracking point, ``False`` where the tracker lost it (its
        coordinates, NaN allowed, are ignored); ``None``: every point was seen.
        """
    def run(
        self,
        observe: Callable[[], tuple[ArrayLike, ArrayLike] | tuple[ArrayLike, ArrayLike, Sequence[int]]],
        apply: Callable[[FloatArray], object],
    ) -> dict[str, Any]:
        """Drives a plant (``observe() -> (points, r[, contacts])``, ``apply(dr)``) to the end.

        Returns the trace once every goal is reached; raises ``PlannerError`` (with
        ``failure`` and ``trace``) if the run fails. An exception from ``observe`` or
        ``apply`` fails the run with a plant failure and propagates.
        """
    def report_plant_error(
        self, message: str, operation: Literal["observe", "apply"] = "apply"
    ) -> Command:
        """Ends the run with a plant failure and returns the failed command."""
    def trace(self) -> dict[str, Any]:
        """The trace so far: ``samples`` (one dict per sample), ``events``, dimensions."""
    def goal_rows(self) -> list[dict[str, Any]]:
        """One dict per goal started: MSE at start, 1/3, 2/3, refits and end."""
    def goal_table(self) -> str:
        """The goal table in Markdown."""
    @property
    def phase(self) -> Literal["initial_motion", "tracking", "done", "failed"]:
        """Where the planner is."""
    @property
    def initial_waypoint(self) -> tuple[int, int] | None:
        """``(path, waypoint)`` being driven to, during the initial motions."""
    @property
    def current_goal(self) -> int | None:
        """The goal being tracked."""
    @property
    def current_mse(self) -> float | None:
        """The last observation's MSE to the current goal (goal 0 during the initial motions)."""
    @property
    def samples(self) -> int:
        """Samples (executed increments) so far."""
    @property
    def dims(self) -> tuple[int, int]:
        """``(m, d)``: gripper DOF and cable coordinates."""
    @property
    def model(self) -> FloatArray | None:
        """The learned ``G``, shape ``(m, d)``, once fitted."""
    @property
    def jacobian(self) -> FloatArray | None:
        """The forward Jacobian ``A``, shape ``(d, m)``, for estimators that have one."""
    @property
    def failure(self) -> dict[str, Any] | None:
        """The failure as a dict, once the planner has failed."""
    @property
    def config(self) -> PlannerConfig:
        """The configuration."""

class Fit:
    """A fitted local model."""

    @property
    def G(self) -> FloatArray:
        """The inverse model, shape ``(m, d)``: ``dr = G dc``."""
    @property
    def A(self) -> FloatArray | None:
        """The forward Jacobian, shape ``(d, m)``, or ``None`` (inverse least squares)."""
    @property
    def report(self) -> FitReport:
        """The fit report."""
    @property
    def estimator(self) -> str:
        """The estimator's name."""

def fit(
    dR: ArrayLike,
    dC: ArrayLike,
    estimator: EstimatorName | str = "inverse-ls",
    **options: Any,
) -> Fit:
    """Fits an estimator on samples: ``dR`` ``(n, m)`` gripper and ``dC`` ``(n, d)`` cable increments.

    ``options`` are the estimator configuration's fields (e.g. ``rcond=1e-6``).
    C-ordered float64 arrays are read in place while the GIL is released: another
    thread must not write to them during the call. Raises ``ValueError`` for bad
    input and ``FitError`` when the samples do not determine a model.
    """

def mse(current: ArrayLike, desired: ArrayLike) -> float:
    """Eq. 2.13: the mean over tracking points of the squared distance."""

def run(
    task: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    n_max: int | None = None,
    t_max: int | None = None,
    estimator: EstimatorName | str | None = None,
    estimator_options: dict[str, Any] | None = None,
    seed: int | None = None,
    max_samples_total: int | None = None,
) -> dict[str, Any]:
    """Runs a scenario (a built-in task or a RON file) and returns ``summary.json``'s content.

    With ``out``, writes ``trace.csv``, ``summary.json``, ``mse.svg`` and
    ``shapes.svg`` there. A failed task is not an exception: ``success`` is False
    and ``failure`` says why.
    """

def check(task: str | os.PathLike[str]) -> str:
    """Validates a scenario without running it and returns its description."""

def tasks() -> list[str]:
    """The built-in tasks' names."""
