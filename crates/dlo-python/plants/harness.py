"""A plant-agnostic runner of the dlo planner on a foreign cable plant.

A plant is any object with the small interface of ``Plant`` (``mujoco_cable`` and
``elastica_cable`` are two). The harness teaches goals in a plant (``teach_goals``),
then runs the user's loop of ``crates/dlo-python/README.md`` on a fresh one (``run``):
observe, ``Planner.step``, apply, until the planner is done or has failed, and
reports what happened and where the time went (``RunResult``).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import time
from typing import Callable, Protocol, Sequence

import numpy as np

import dlo

#: The MSE threshold of every goal, mm^2 (eq. 2.13).
THRESHOLD = 2.0
#: u of eq. 2.12: the largest norm of one control decision.
STEP_BOUND = 5.0
#: The largest norm of one executed increment (one sample).
SAMPLE_INCREMENT = 0.5
#: The initial motion: this many mm along x, y and z in turn, then yaw (rad), then back.
INITIAL_TRANSLATION = 5.0
INITIAL_YAW = 0.1

#: Gripper configurations (x, y, z in mm, yaw in rad) of the goals, taught in order
#: from the plants' start (180, 0, 100, 0); each hop is a straight line in r.
#: Set "A": every hop 50 to 110 mm and at most 1 rad. Set "B", harder: hops of 150,
#: 200 and 90 mm with the yaw swung by 2.6, 3.0 and 2.2 rad (each below pi, so the
#: taught way round is the short one).
GOAL_POSES = {
    "A": (
        (160.0, 40.0, 120.0, 0.5),
        (130.0, 70.0, 90.0, 1.0),
        (170.0, -20.0, 110.0, 0.0),
    ),
    "B": (
        (70.0, 100.0, 140.0, 2.6),
        (150.0, -60.0, 60.0, -0.4),
        (100.0, -90.0, 130.0, -2.6),
    ),
}


class Plant(Protocol):
    """What the harness needs of a plant: a configuration, observations and moves."""

    r: np.ndarray  # the gripper configuration (mm, rad), updated by apply
    samples: int  # samples executed by apply
    seconds: float  # wall time spent inside apply and observe

    def observe(self) -> np.ndarray:
        """The tracked points as the tracker reports them, (N_t, 3) in mm."""

    def points(self) -> np.ndarray:
        """The true tracked points now, (N_t, 3) in mm."""

    def apply(self, dr: np.ndarray) -> None:
        """Executes one gripper increment (one sample)."""

    def teach(self, r: Sequence[float]) -> np.ndarray:
        """Drives to configuration r, settles fully and returns the true points."""


PlantFactory = Callable[[], Plant]


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What one run did: its outcome, its goals, its samples and its time.

    outcome: the last command's kind, ``"done"`` or ``"failed"``; failure_kind and
        message: the failure's kind and ``Command.message`` (``None`` when done).
    goals_reached / n_goals: goals the planner reached, of those it had.
    samples: samples executed; samples_to_last_goal: the sample count when the last
        goal was reached (``None`` unless every goal was).
    moves: ``"move"`` commands the loop executed; trace_samples: the samples in
        ``Planner.trace()``; plant_samples: the plant's own count of applied samples.
    planner_seconds: time inside ``Planner.step``; plant_seconds: time inside the
        plant's ``observe`` and ``apply``.
    final_mse: per goal started, ``final_mse`` of ``Planner.goal_rows()`` (what the
        planner saw); true_mse: per goal reached, the MSE of the plant's true points
        when it was reached.
    """

    outcome: str
    failure_kind: str | None
    message: str | None
    goals_reached: int
    n_goals: int
    samples: int
    samples_to_last_goal: int | None
    moves: int
    trace_samples: int
    plant_samples: int
    planner_seconds: float
    plant_seconds: float
    final_mse: tuple[float | None, ...]
    true_mse: tuple[float, ...]

    @property
    def success(self) -> bool:
        """Every goal reached."""
        return self.outcome == "done" and self.goals_reached == self.n_goals


class Tracker:
    """A tracker's Gaussian error: ``sigma`` mm per coordinate from a seeded generator."""

    def __init__(self, sigma: float, seed: int) -> None:
        self.sigma = float(sigma)
        self._rng = np.random.default_rng(seed)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """The points as this tracker reports them (unchanged when sigma is 0)."""
        if self.sigma <= 0.0:
            return points
        return points + self._rng.normal(0.0, self.sigma, points.shape)


def initial_paths(
    r0: Sequence[float], translation: float = INITIAL_TRANSLATION, yaw: float = INITIAL_YAW
) -> list[list[list[float]]]:
    """One initial path from r0: -x, +y, +z by ``translation`` mm in turn, +``yaw``, then r0."""
    r0 = np.asarray(r0, dtype=float)
    steps = np.array(
        [
            [-translation, 0.0, 0.0, 0.0],
            [-translation, translation, 0.0, 0.0],
            [-translation, translation, translation, 0.0],
            [-translation, translation, translation, yaw],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    return [[list(r0 + step) for step in steps]]


def teach_goals(factory: PlantFactory, poses: Sequence[Sequence[float]]) -> list[np.ndarray]:
    """The goals taught in one fresh plant: driven to each pose in order, settled, recorded."""
    plant = factory()
    return [plant.teach(pose) for pose in poses]


def has_default_window() -> bool:
    """Whether the installed ``dlo.PlannerConfig`` runs without n_max and t_max."""
    probe = np.zeros((1, 3))
    try:
        dlo.PlannerConfig(
            goals=[probe], thresholds=[1.0], initial_paths=[[[1.0]]],
            sample_increment=0.5, step_bound=5.0,
        )
    except TypeError:
        return False
    except ValueError:  # the signature took it; the probe's values are another matter
        return True
    return True


def planner_config(
    goals: Sequence[np.ndarray],
    r0: Sequence[float],
    *,
    threshold: float = THRESHOLD,
    estimator: str = "inverse-ls",
    sigma: float = 0.0,
    n_max: int | None = None,
    t_max: int | None = None,
    sample_increment: float = SAMPLE_INCREMENT,
    step_bound: float = STEP_BOUND,
    max_samples_total: int | None = None,
) -> dlo.PlannerConfig:
    """The planner's configuration; n_max, t_max and the budget are passed only when given.

    With sigma > 0 the planner is told the tracker's accuracy (``tracker_std``), as
    robot code would be.
    """
    options = {}
    if n_max is not None:
        options["n_max"] = n_max
    if t_max is not None:
        options["t_max"] = t_max
    if max_samples_total is not None:
        options["max_samples_total"] = max_samples_total
    if sigma > 0.0:
        options["tracker_std"] = sigma
    return dlo.PlannerConfig(
        goals=list(goals),
        thresholds=[threshold] * len(goals),
        initial_paths=initial_paths(r0),
        sample_increment=sample_increment,
        step_bound=step_bound,
        estimator=estimator,
        **options,
    )


def run(
    factory: PlantFactory,
    goals: Sequence[np.ndarray],
    *,
    estimator: str = "inverse-ls",
    sigma: float = 0.0,
    seed: int = 0,
    n_max: int | None = None,
    t_max: int | None = None,
    sample_increment: float = SAMPLE_INCREMENT,
    step_bound: float = STEP_BOUND,
    threshold: float = THRESHOLD,
    max_samples_total: int | None = None,
) -> RunResult:
    """Runs the planner on a fresh plant from ``factory`` to ``goals`` and reports the run.

    The loop is the user's: observe (through a ``Tracker(sigma, seed)``),
    ``Planner.step``, apply the move, until ``"done"`` or ``"failed"``. An exception
    from the plant ends the run as the planner's plant failure.
    """
    plant = factory()
    tracker = Tracker(sigma, seed)
    config = planner_config(
        goals, plant.r, threshold=threshold, estimator=estimator, sigma=sigma,
        n_max=n_max, t_max=t_max, sample_increment=sample_increment,
        step_bound=step_bound, max_samples_total=max_samples_total,
    )
    planner = dlo.Planner(config)
    planner_seconds = plant_seconds = 0.0
    moves = 0
    samples_to_last_goal = None
    true_mse = []
    while True:
        started = time.perf_counter()
        points = plant.observe()
        # The pose stamped with the points: with a delayed tracker, the pose when the
        # cable was captured, not the pose now.
        pose = plant.observed_pose()
        plant_seconds += time.perf_counter() - started
        started = time.perf_counter()
        command = planner.step(tracker(points), pose)
        planner_seconds += time.perf_counter() - started
        if command.kind == "move":
            started = time.perf_counter()
            try:
                plant.apply(command.dr)
            except Exception as error:  # the plant's failure ends the run, as Planner.run does
                command = planner.report_plant_error(f"{type(error).__name__}: {error}", "apply")
                break
            finally:
                plant_seconds += time.perf_counter() - started
            moves += 1
        elif command.kind == "goal_reached":
            true_mse.append(dlo.mse(plant.points(), goals[command.goal]))
            if command.goal == len(goals) - 1:
                samples_to_last_goal = planner.samples
        else:
            break
    rows = planner.goal_rows()
    failure = command.failure or {}
    return RunResult(
        outcome=command.kind,
        failure_kind=failure.get("kind"),
        message=command.message,
        goals_reached=sum(bool(row["reached"]) for row in rows),
        n_goals=len(goals),
        samples=planner.samples,
        samples_to_last_goal=samples_to_last_goal,
        moves=moves,
        trace_samples=len(planner.trace()["samples"]),
        plant_samples=plant.samples,
        planner_seconds=planner_seconds,
        plant_seconds=plant_seconds,
        final_mse=tuple(row["final_mse"] for row in rows),
        true_mse=tuple(true_mse),
    )


#: One run for ``run_many``: a picklable plant factory, the goals and ``run``'s keywords.
RunSpec = tuple[PlantFactory, Sequence[np.ndarray], dict]


def _run_spec(spec: RunSpec) -> RunResult:
    """``run`` on one spec (a module-level function, so that a pool can pickle it)."""
    factory, goals, options = spec
    return run(factory, goals, **options)


def run_many(specs: Sequence[RunSpec], processes: int = 2) -> list[RunResult]:
    """Runs every spec, ``processes`` at a time, and returns the results in the specs' order.

    The factories must be picklable (a class, or a ``functools.partial`` of one, from
    an importable module).
    """
    if processes <= 1 or len(specs) <= 1:
        return [_run_spec(spec) for spec in specs]
    with multiprocessing.Pool(min(processes, len(specs))) as pool:
        return pool.map(_run_spec, specs, chunksize=1)
