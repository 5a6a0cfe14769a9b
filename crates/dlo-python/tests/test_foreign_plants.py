"""The planner on cables from simulators this project did not write (MuJoCo, PyElastica).

A short version of benches/python/foreign_plants.py for CI: on each plant of
crates/dlo-python/plants/ (goal set A), the planner with its defaults reaches every
goal noise-free, with a noisy tracker (one seed) and on the under-settled variant;
and the harness's accounting holds (the goals taught are distinct, the plant's time
is counted, the trace has one sample per move executed). mujoco and pyelastica are
required, as numpy is: CI installs them.
"""

import functools
import pathlib
import sys

import numpy as np
import pytest

import dlo

PLANTS_DIR = pathlib.Path(__file__).resolve().parents[1] / "plants"
sys.path.insert(0, str(PLANTS_DIR))

import harness  # noqa: E402
from elastica_cable import ElasticaCable  # noqa: E402
from mujoco_cable import MujocoCable  # noqa: E402

PLANTS = {"mujoco": MujocoCable, "elastica": ElasticaCable}
GOAL_SET = "A"
#: The planner's defaults; a hand-tuned window only if the package still requires one.
WINDOW = {} if harness.has_default_window() else {"n_max": 500, "t_max": 100}
NOISE_SIGMA, NOISE_SEED = 0.5, 1
#: A third of each plant's settle steps, and observations two samples old.
UNDER_SETTLED = {"mujoco": {"settle_steps": 20, "delay": 2},
                 "elastica": {"settle_steps": 66, "delay": 2}}
#: Ends a run that neither converges nor stalls (set A takes about 450 samples).
BUDGET = 4000
CASES = ("noise-free", "noisy", "under-settled")


@pytest.fixture(scope="module")
def taught():
    """Per plant: the start shape and goal set A taught in it (in this process, so that
    PyElastica's numba kernels are compiled once, before the runs' processes fork)."""
    return {name: (plant().points(), harness.teach_goals(plant, harness.GOAL_POSES[GOAL_SET]))
            for name, plant in PLANTS.items()}


@pytest.fixture(scope="module")
def runs(taught):
    """Every (plant, case) run, two processes at a time."""
    keys, specs = [], []
    for name, plant in PLANTS.items():
        goals = taught[name][1]
        cases = {
            "noise-free": (plant, {}),
            "noisy": (plant, {"sigma": NOISE_SIGMA, "seed": NOISE_SEED}),
            "under-settled": (functools.partial(plant, **UNDER_SETTLED[name]), {}),
        }
        for case, (factory, options) in cases.items():
            keys.append((name, case))
            specs.append((factory, goals, dict(WINDOW, max_samples_total=BUDGET, **options)))
    return dict(zip(keys, harness.run_many(specs, processes=2)))


@pytest.mark.parametrize("plant", PLANTS)
def test_taught_goals_are_distinct(taught, plant):
    """Every two goals, and each goal and the start, differ by far more than the threshold."""
    start, goals = taught[plant]
    shapes = [start] + goals
    for i in range(len(shapes)):
        for j in range(i + 1, len(shapes)):
            assert dlo.mse(shapes[i], shapes[j]) > 50 * harness.THRESHOLD, (i, j)
    assert all(np.isfinite(goal).all() and goal.shape == (20, 3) for goal in goals)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("plant", PLANTS)
def test_reaches_every_goal(runs, plant, case):
    """The planner reaches all three goals; noise-free, within the threshold on the true
    cable, with noise within twice it (the under-settled plant's observations are two
    samples old, so what it calls reached is judged on the shape it sees, not bounded here)."""
    result = runs[(plant, case)]
    assert result.success, f"{result.outcome} after {result.samples} samples: {result.message}"
    assert result.samples_to_last_goal == result.samples
    assert len(result.true_mse) == 3
    if case != "under-settled":
        bound = harness.THRESHOLD * (2.0 if case == "noisy" else 1.0)
        assert max(result.true_mse) <= bound, result.true_mse


@pytest.mark.parametrize("plant", PLANTS)
def test_plant_time_is_counted(runs, plant):
    """The plant's time is measured, and a simulator costs more per sample than the planner."""
    result = runs[(plant, "noise-free")]
    assert result.plant_seconds > result.planner_seconds > 0.0
    assert result.plant_seconds / result.samples > 1e-4  # a real simulation ran: > 0.1 ms


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("plant", PLANTS)
def test_trace_has_one_sample_per_move(runs, plant, case):
    """The trace's samples, the planner's count, the moves executed and the plant's agree."""
    result = runs[(plant, case)]
    assert result.moves > 0
    assert result.trace_samples == result.samples == result.moves == result.plant_samples
