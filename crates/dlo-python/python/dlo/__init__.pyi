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

EVERY_SAMPLE_GOAL_CONFIDENCE: float
"""The goal test's standard errors with goal_test "every-sample" (``dlo run``'s)."""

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

DecisionKind = Literal["constrained", "unconstrained"]
WindowKind = Literal["fixed", "adaptive"]
DofName = Literal["x", "y", "z", "roll", "pitch", "yaw"]
PriorUsage = Literal["regularised", "start", "alone"]

class DecisionOptions(TypedDict, total=False):
    """``decision=`` as a dict: the constrained decision's settings."""

    kind: DecisionKind
    tracking_points: bool
    max_iterations: int

class WindowOptions(TypedDict, total=False):
    """``window=`` as a dict: the adaptive window's settings."""

    kind: WindowKind
    min: int
    max_error: float
    keep: float

class ShapeFilterOptions(TypedDict, total=False):
    """``shape_filter=``: the shape estimate's settings."""

    measurement_std: float
    model_error: float
    process_std: float | None
    gate: float
    max_rejections: int
    goal_confidence: float
    samples: Literal["estimate", "observations"]

class PriorDof(TypedDict, total=False):
    """One DOF of ``prior["dofs"]`` in the general form."""

    kind: Literal["translation", "rotation"]
    axis: Sequence[float]
    gripper: int

class RegularisationOptions(TypedDict, total=False):
    """``prior["usage"]`` as a dict: how strongly fits are pulled towards the prior."""

    kind: Literal["regularised"]
    samples: float
    half_life: float

class PriorOptions(TypedDict, total=False):
    """``prior=``: the diminishing-rigidity prior (``grasps`` and ``dofs`` required)."""

    kind: Literal["diminishing-rigidity"]
    grasps: Sequence[float] | ArrayLike
    dofs: Sequence[DofName | tuple[int, DofName] | PriorDof]
    point_arc_lengths: Sequence[float] | ArrayLike
    length: float
    translation: float
    rotation: float
    usage: PriorUsage | RegularisationOptions

class TravelOptions(TypedDict, total=False):
    """``travel=`` as a dict: the window and the refit period in step bounds of travel."""

    window: float
    refit: float

class RecoveryOptions(TypedDict, total=False):
    """``recovery=`` as a dict: the recovery from false fixed points."""

    patience: int
    min_relative_improvement: float
    probe: float
    local_travel: float
    max_per_goal: int

class PlannerConfig:
    """The planner's configuration; every rule is checked when it is made (``ValueError``).

    Left out, a setting takes the default ``dlo run`` gives a scenario that leaves it
    out (the goal tested after every sample, the constrained decision), else the
    planner library's.

    goals: one ``(N_t, 3)`` array (or flat ``(3 N_t,)``) per desired cable
        configuration, in order; or one ``(goals, N_t, 3)`` array.
    thresholds: eps_i per goal, in eq. 2.13 units (mean squared point distance).
    initial_paths: paths of absolute gripper waypoints, each a ``(waypoints, m)``
        array or a list of waypoints, driven in order along straight lines; may be
        empty with a prior.
    n_max: samples kept in the window at most; t_max: refit every t_max samples at
        most; ``None`` (the default): the planner library's defaults.
    sample_increment: the largest norm of one executed increment (one sample);
        required (``ValueError`` if ``None``).
    step_bound: u of eq. 2.12, the largest norm of one control decision (keyword,
        required: a length has no unit-free default; the thesis uses 5 mm with
        sample_increment 0.05 mm).
    estimator, estimator_options: the estimator's name and its configuration's
        fields (e.g. ``{"rcond": 1e-6}``); unknown fields raise ``ValueError``.
    dof: gripper DOF m; inferred from the first waypoint (or dof_scales, limits,
        excitation, the prior's dofs) when not given.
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
    tracker_std: the tracker's error per coordinate, shorthand for
        ``shape_filter={"measurement_std": ...}``; above 0 the planner works on its
        shape estimate (outliers gated, hidden points predicted) instead of the raw
        points (default 0).
    shape_filter: the shape estimate's settings, each optional: measurement_std (0),
        model_error (0.3), process_std (None: measurement_std / 20), gate (16),
        max_rejections (8), goal_confidence (standard errors the goal test allows
        for: ``EVERY_SAMPLE_GOAL_CONFIDENCE`` with goal_test ``"every-sample"``, else
        1), samples (``"estimate"`` or ``"observations"``).
    trace: what ``Planner.trace()`` keeps: ``"full"`` (default), ``"off"``, or
        ``(samples, events)``, at least that many of the newest records and at most
        twice as many, for bounded memory on a long run; ``goal_rows()`` stays whole.
    goal_test: when the goal is tested: ``"every-sample"`` (the default: after every
        sample too, so a decision stops where the cable enters the goal) or
        ``"decisions"`` (before each control decision only, Algorithm 2's).
    decision: ``"constrained"`` (the default: the nearest increment to the model's
        that keeps the step bound, the limits and the obstacle constraints given to
        ``step``; with none, the thesis's step itself), ``"unconstrained"`` (the
        thesis's law, then a clamp at the limits), or a dict
        (``{"kind": "constrained", "tracking_points": True, "max_iterations": 50}``).
    window: ``"fixed"`` (the default: the newest n_max samples), ``"adaptive"`` (cut
        when the model stops predicting, grown back up to n_max), or a dict
        (``{"kind": "adaptive", "min": 200, "max_error": 0.5, "keep": 0.75}``; min
        default 200; one above half of n_max acts as that half).
    prior: the diminishing-rigidity prior (a model from the cable's geometry; with it
        ``initial_paths`` may be empty): grasps (the arc length at which each gripper
        holds the cable), dofs (``"x"``, ``"y"``, ``"z"`` translate gripper 0 along a
        world axis, ``"roll"``, ``"pitch"``, ``"yaw"`` rotate it about one;
        ``(gripper, name)`` for another gripper; or a ``PriorDof``),
        point_arc_lengths (default evenly over ``length``), length (default the span
        of point_arc_lengths), translation and rotation (e-foldings over the cable's
        length, default 2 each, at most 50), usage (``"regularised"``, the default,
        ``"start"``, ``"alone"``, or ``{"samples": 200, "half_life": 2000}``).
    travel: the window and the refit period in gripper travel, n_max and t_max then
        caps: ``"on"``/``True`` (the default, ``{"window": 50, "refit": 10}`` step
        bounds), ``"off"``/``False`` (windows in samples alone), or a dict.
    recovery: the recovery from false fixed points (a probe of every DOF and a local
        fit when the steps collapse or the MSE stops falling): ``"on"``/``True`` (the
        default), ``"off"``/``False``, or a dict of its fields.
    zero_step: a proposal at most this fraction of the step bound is a zero step
        (default the library's, 0.01).
    """

    def __init__(
        self,
        goals: Sequence[ArrayLike] | ArrayLike,
        thresholds: Sequence[float] | ArrayLike,
        initial_paths: Sequence[Sequence[Sequence[float]] | ArrayLike],
        n_max: int | None = None,
        t_max: int | None = None,
        sample_increment: float | None = None,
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
        shape_filter: ShapeFilterOptions | None = None,
        trace: Literal["full", "off"] | tuple[int, int] | None = None,
        goal_test: Literal["decisions", "every-sample"] | None = None,
        decision: DecisionKind | DecisionOptions | None = None,
        window: WindowKind | WindowOptions | None = None,
        prior: PriorOptions | None = None,
        travel: Literal["on", "off"] | bool | TravelOptions | None = None,
        recovery: Literal["on", "off"] | bool | RecoveryOptions | None = None,
        zero_step: float | None = None,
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
        """The MSE to the current goal of the shape the planner works on.

        With a tracker's noise set (``tracker_std``, ``shape_filter``), its filtered
        estimate of the tracking points; noise-free, the observation itself. For
        ``"goal_reached"``, the MSE the goal was reached with.
        """
    @property
    def observed_mse(self) -> float | None:
        """The raw observation's MSE (its visible points) to the current goal."""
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
        visible: Sequence[bool] | ArrayLike | None = None,
        *,
        a: ArrayLike | None = None,
        b: ArrayLike | None = None,
        row_ids: Sequence[int] | None = None,
        gaps: ArrayLike | None = None,
        normals: ArrayLike | None = None,
        gap_points: Sequence[int] | None = None,
        gap_obstacles: Sequence[int] | None = None,
    ) -> Command:
        """Takes in an observation and answers what to do next.

        points: the tracking points, ``(N_t, 3)`` (or flat ``(3 N_t,)``); r: the
        gripper configuration, ``(m,)``; contacts: the obstacle ids touched now, or
        ``None`` if not sensed; visible: one flag per tracking point, ``False`` where
        the tracker lost it (its coordinates, NaN allowed, are ignored); ``None``:
        every point was seen.

        The obstacles, for the constrained decision (linearised at this observation):
        a, b: rows ``a @ dr <= b`` on the gripper increment (``(rows, m)``,
        ``(rows,)``), row_ids naming them (default 0, 1, ...); gaps, normals: tracking
        points' gaps to obstacles ``(k,)`` and the obstacles' outward unit normals
        ``(k, 3)``, kept positive through the model, with gap_points (default
        ``0..N_t`` when k == N_t) and gap_obstacles (default 0).

        A wrong shape, a non-finite visible point or configuration, or an index out
        of range raises ``ValueError`` naming the argument and leaves the planner as
        it was.
        """
    def run(
        self,
        observe: Callable[[], tuple[ArrayLike, ArrayLike] | tuple[ArrayLike, ArrayLike, Sequence[int]] | dict[str, Any]] | Any,
        apply: Callable[[FloatArray], object] | None = None,
    ) -> dict[str, Any]:
        """Drives a plant to the end: ``run(plant)`` or ``run(observe, apply)``.

        ``plant`` has ``observe()`` and ``apply(dr)`` methods. ``observe()`` returns
        ``(points, r)``, ``(points, r, contacts)`` or a dict of ``step``'s arguments.
        Returns the trace once every goal is reached; raises ``PlannerError`` (with
        ``failure`` and ``trace``) if the run fails. An exception from ``observe`` or
        ``apply``, or an observation ``step`` refuses, fails the run with a plant
        failure and propagates; the planner keeps its trace.
        """
    def report_plant_error(
        self, message: str, operation: Literal["observe", "apply"] = "apply"
    ) -> Command:
        """Ends the run with a plant failure and returns the failed command."""
    def trace(self) -> dict[str, Any]:
        """The trace so far: ``samples`` (one dict per sample), ``events``, dimensions."""
    def goal_rows(self) -> list[dict[str, Any]]:
        """One dict per goal started: MSE at start, 1/3, 2/3, refits and end; whole whatever ``trace=`` keeps."""
    def goal_table(self) -> str:
        """The goal table in Markdown (from ``goal_rows()``)."""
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
        """The MSE to the current goal (goal 0 during the initial motions) of the shape the planner works on.

        With a tracker's noise set, its filtered estimate; noise-free, the last
        observation itself.
        """
    @property
    def observed_mse(self) -> float | None:
        """The last raw observation's MSE (its visible points) to the current goal."""
    @property
    def wants_constraints(self) -> bool:
        """Whether the next ``step`` may decide with the obstacle constraints."""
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

class Tracker:
    """dlo-track's point-cloud tracker: an ordered chain of nodes (metres) fitted to
    each cloud of a depth camera (a Gaussian mixture with an outlier weight, motion
    coherence, kept edge lengths and held nodes; see ``docs/tracking.md``).

    ``options`` are ``TrackerConfig``'s fields (``outlier_weight``, ``beta``,
    ``lambda``, ``max_iterations``, ``surface_offset``, ``camera_position``,
    ``reinit_on_lost``, ``max_points``, ``max_input_points``, ...); an unknown name
    or a value out of range raises ``ValueError``.
    """

    def __init__(self, initial: ArrayLike, **options: Any) -> None:
        """Starts from ``initial``, an ``(N, 3)`` array of the chain's nodes in order."""
    @staticmethod
    def from_cloud(
        cloud: ArrayLike, n_nodes: int, expected_length: float | None = None, **options: Any
    ) -> Tracker:
        """Finds a first chain of ``n_nodes`` in ``cloud`` (its skeleton); the
        direction along the cable is not defined."""
    def update(
        self, cloud: ArrayLike, held: dict[int, ArrayLike] | None = None
    ) -> FloatArray:
        """Fits the chain to ``cloud``, a ``(P, 3)`` float64 array (any order; stray
        points allowed; non-finite rows dropped; above ``max_points`` subsampled,
        above ``max_input_points`` refused), with the ``held`` nodes fixed at the
        given positions. Returns the ``(N, 3)`` chain; an empty cloud or a cloud far
        from the chain reports ``lost``."""
    @property
    def nodes(self) -> FloatArray:
        """The chain now, ``(N, 3)``."""
    @property
    def visibility(self) -> FloatArray:
        """Per node, in [0, 1]: how much of the last cloud it explained."""
    @property
    def variance(self) -> FloatArray:
        """Per node: its positional uncertainty, m² (finite, positive)."""
    @property
    def sigma2(self) -> float:
        """The mixture's variance at the last update, m²."""
    @property
    def iterations(self) -> int:
        """EM iterations of the last update."""
    @property
    def lost(self) -> bool:
        """Whether the last update lost the cable."""
    @property
    def events(self) -> list[Any]:
        """The last update's events (lost, re-initialised, subsampled, ...)."""
    @property
    def config(self) -> dict[str, Any]:
        """The settings, as ``TrackerConfig``'s fields."""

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
    camera: Literal["top", "off"] | None = None,
    friction: float | None = None,
) -> dict[str, Any]:
    """Runs a scenario (a built-in task or a RON file) and returns ``summary.json``'s content.

    With ``out``, writes ``trace.csv``, ``summary.json``, ``mse.svg`` and
    ``shapes.svg`` there. A failed task is not an exception: ``success`` is False
    and ``failure`` says why. ``camera="top"`` observes the cable through a
    simulated depth camera and the point-cloud tracker (the summary then has
    ``tracking``); ``friction`` is the table's Coulomb coefficient.
    """

def check(task: str | os.PathLike[str]) -> str:
    """Validates a scenario without running it and returns its description."""

def tasks() -> list[str]:
    """The built-in tasks' names."""
