"""dlo: shaping cables with robots, without a model of the cable.

The planner of the thesis *Analyzing Local Models for the Robotic Manipulation of
Deformable Linear Objects* (Algorithms 1 and 2), its local-model estimators and its
simulated tasks, from Rust, with numpy arrays in and out.

- ``PlannerConfig`` and ``Planner``: the sans-IO planner; ``Planner.step(points, r)``
  takes an observation (the cable's tracking points as an ``(N_t, 3)`` array and the
  gripper configuration) and returns a ``Command`` (``kind`` is ``"move"``,
  ``"goal_reached"``, ``"done"`` or ``"failed"``); ``Planner.run(observe, apply)``
  does the loop.
- ``fit(dR, dC, estimator="inverse-ls", **options)``: one local model fitted on a
  batch of samples, ``G`` (``dr = G dc``) and the forward Jacobian ``A`` where the
  estimator has one, with the fit report.
- ``run(task_or_path, out=None)``: a scenario (``"task-a"``, ``"task-b"``,
  ``"task-c"`` or a RON file) run in the simulator; returns ``summary.json``'s
  content. ``check(path)`` validates one, ``tasks()`` lists the built-in ones.
- ``Tracker(initial, **options)``: the point-cloud tracker for a user's own camera and
  segmentation; ``tracker.update(cloud, held=None)`` takes a ``(P, 3)`` cloud (metres)
  and returns the ``(N, 3)`` chain, with ``visibility``, ``variance`` and ``lost``.

Bad input raises ``ValueError`` (or ``TypeError``) with the library's message, which
names the field, the value and the rule; ``FitError`` (a ``ValueError``) when the
samples do not determine a model; ``PlannerError`` when a run fails.
"""

from importlib.metadata import PackageNotFoundError, version

from ._native import (
    ESTIMATORS,
    EVERY_SAMPLE_GOAL_CONFIDENCE,
    Command,
    Fit,
    FitError,
    Planner,
    PlannerConfig,
    PlannerError,
    Tracker,
    check,
    fit,
    mse,
    run,
    tasks,
)

try:
    __version__ = version("dlo")
except PackageNotFoundError:  # imported from a source tree, not installed
    __version__ = "0+unknown"

__all__ = [
    "ESTIMATORS",
    "EVERY_SAMPLE_GOAL_CONFIDENCE",
    "Command",
    "Fit",
    "FitError",
    "Planner",
    "PlannerConfig",
    "PlannerError",
    "Tracker",
    "check",
    "fit",
    "mse",
    "run",
    "tasks",
]
