#!/usr/bin/env python3
"""The planner on cables simulated by simulators this project did not write.

"Any plant, no tuning": runs the dlo planner, through the public Python API, on the
two foreign plants of crates/dlo-python/plants/ (a MuJoCo 4.2 flexcomp rod and a
PyElastica 1.0 Cosserat rod; 200 mm, one end fixed, the other in a 4-DOF gripper
x, y, z, yaw; gravity; 3D), each with its own taught goals (goal sets A and B of
harness.GOAL_POSES, 2 mm^2 thresholds, step bound 5 mm, 0.5 mm samples), and for
each plant and goal set these configurations:

  * defaults: noise-free, n_max and t_max left to the planner;
  * sigma=0.5: a tracker with 0.5 mm Gaussian error per coordinate, seeds 1..N
    (the planner is told tracker_std=0.5); successes counted;
  * n_max=5000,t_max=500 given;
  * 0.05 mm samples (sample_increment=0.05, defaults otherwise);
  * each estimator (inverse-ls, forward-ls, rls, broyden, robust-ls), noise-free;
  * the hand-tuned window n_max=500, t_max=100;
  * under-settled: a third of the plant's settle steps and observations 2 samples old.

If the installed package still requires n_max and t_max, the rows that leave them
out run with a stand-in window (500/100 at 0.5 mm, scaled by 0.5/increment) and
say so. Every run has a sample budget (--budget samples at 0.5 mm, scaled the same
way) so that a run that neither converges nor stalls ends.

Writes to --out (default results/foreign-plants/): runs.csv (one row per run),
summary.csv and summary.md (one row per configuration: goals reached, samples to
the last goal, planner and plant time, per-sample plant cost), with the failures'
messages, the plants' costs (construction, numba's cold compilation, per sample)
and the provenance (package build time, git commit, simulator versions).

Usage (from the workspace root, with the package installed):
    python benches/python/foreign_plants.py [--out DIR] [--processes 2] [--seeds 10]
        [--plants mujoco,elastica] [--goal-sets A,B] [--budget 10000]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import functools
import inspect
import multiprocessing
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
PLANTS_DIR = ROOT / "crates" / "dlo-python" / "plants"
sys.path.insert(0, str(PLANTS_DIR))

import dlo  # noqa: E402
import harness  # noqa: E402
from elastica_cable import ElasticaCable  # noqa: E402
from mujoco_cable import MujocoCable  # noqa: E402

PLANTS = {"mujoco": MujocoCable, "elastica": ElasticaCable}
ESTIMATORS = ("inverse-ls", "forward-ls", "rls", "broyden", "robust-ls")
HAND_TUNED = {"n_max": 500, "t_max": 100}
BIG_WINDOW = {"n_max": 5000, "t_max": 500}
SIGMA = 0.5
FINE_INCREMENT = 0.05
UNDER_SETTLED_DELAY = 2


@dataclasses.dataclass(frozen=True)
class Config:
    """One row of the summary: a label, the plant's keywords and ``harness.run``'s."""

    label: str
    plant_options: dict
    run_options: dict
    seeds: tuple[int, ...] = (0,)


def configurations(plant: str, seeds: int, stand_in: bool) -> list[Config]:
    """The summary's rows for one plant, in table order."""
    base_settle = inspect.signature(PLANTS[plant]).parameters["settle_steps"].default
    under = {"settle_steps": base_settle // 3, "delay": UNDER_SETTLED_DELAY}

    def default_window(increment: float) -> dict:
        """No window (the planner's defaults), or the stand-in scaled to the increment."""
        if not stand_in:
            return {}
        scale = round(harness.SAMPLE_INCREMENT / increment)
        return {"n_max": HAND_TUNED["n_max"] * scale, "t_max": HAND_TUNED["t_max"] * scale}

    window = default_window(harness.SAMPLE_INCREMENT)
    rows = [
        Config("defaults (inverse-ls)", {}, dict(window)),
        Config(f"sigma={SIGMA} (seeds 1..{seeds})", {}, dict(window, sigma=SIGMA),
               tuple(range(1, seeds + 1))),
        Config("n_max=5000,t_max=500", {}, dict(BIG_WINDOW)),
        Config(f"{FINE_INCREMENT} mm samples", {},
               dict(default_window(FINE_INCREMENT), sample_increment=FINE_INCREMENT)),
    ]
    rows += [Config(f"estimator {name}", {}, dict(window, estimator=name))
             for name in ESTIMATORS[1:]]
    rows += [
        Config("hand-tuned n_max=500,t_max=100", {}, dict(HAND_TUNED)),
        Config(f"under-settled (settle {under['settle_steps']}/{base_settle}, delay "
               f"{UNDER_SETTLED_DELAY})", under, dict(window)),
    ]
    return rows


def budget_for(options: dict, budget: int) -> int:
    """The run's sample budget: ``budget`` at 0.5 mm samples, scaled by 0.5/increment."""
    increment = options.get("sample_increment", harness.SAMPLE_INCREMENT)
    return int(round(budget * harness.SAMPLE_INCREMENT / increment))


def taught_goals(plant: str, goal_set: str) -> list[np.ndarray]:
    """The goal set taught in the plant (a pool task)."""
    return harness.teach_goals(PLANTS[plant], harness.GOAL_POSES[goal_set])


def plant_costs(plant: str, samples: int = 200) -> dict:
    """What the plant costs: construction (warm), and per sample over random 0.5 mm moves."""
    started = time.perf_counter()
    cable = PLANTS[plant]()
    made = time.perf_counter() - started
    rng = np.random.default_rng(0)
    steps = cable.sim_steps
    for _ in range(samples):
        dr = rng.normal(size=4) * np.array([1.0, 1.0, 1.0, 0.01])
        cable.apply(0.5 * dr / np.linalg.norm(dr))
        cable.observe()
    return {
        "construct_s": made,
        "per_sample_ms": 1000.0 * cable.seconds / samples,
        "steps_per_sample": (cable.sim_steps - steps) / samples,
    }


def cold_elastica_seconds() -> float | None:
    """ElasticaCable() in a fresh process with an empty numba cache: numba's cold compile."""
    code = ("import sys, time; sys.path.insert(0, sys.argv[1]); t = time.perf_counter(); "
            "from elastica_cable import ElasticaCable; ElasticaCable(); "
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        done = subprocess.run([sys.executable, "-c", code, str(PLANTS_DIR)], env=env,
                              capture_output=True, text=True, check=False)
    try:
        return float(done.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None


def package_build() -> str:
    """When the installed dlo extension was built (its file's modification time, UTC)."""
    natives = sorted(pathlib.Path(dlo.__file__).parent.glob("_native*"))
    if not natives:
        return "?"
    return datetime.datetime.fromtimestamp(
        natives[0].stat().st_mtime, datetime.timezone.utc).isoformat(timespec="seconds")


def provenance(build_at_start: str) -> dict:
    """Where the numbers come from: the package build, the commit, the versions."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True, check=False).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "crates"],
                           capture_output=True, text=True, check=False).stdout.strip()
    import elastica
    import mujoco
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "dlo_build": build_at_start if package_build() == build_at_start
        else f"{build_at_start}, REINSTALLED during the run ({package_build()})",
        "commit": commit + (" (crates/ modified)" if dirty else ""),
        "mujoco": mujoco.__version__,
        "pyelastica": getattr(elastica, "__version__", "1.0"),
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
    }


def row_fields(results: list[harness.RunResult]) -> dict:
    """The summary's columns for one configuration's runs."""
    ok = [r for r in results if r.success]
    chosen = ok if ok else results
    to_last = [r.samples_to_last_goal for r in ok]
    samples = sum(r.samples for r in results)
    plant_s = sum(r.plant_seconds for r in results)
    return {
        "runs": len(results),
        "successes": len(ok),
        "goals_reached": str(min(r.goals_reached for r in results)) if len(
            {r.goals_reached for r in results}) == 1
        else f"{min(r.goals_reached for r in results)}-{max(r.goals_reached for r in results)}",
        "samples_to_last_goal": int(statistics.median(to_last)) if to_last else None,
        "samples": int(statistics.median(r.samples for r in chosen)),
        "planner_s": statistics.mean(r.planner_seconds for r in results),
        "plant_s": statistics.mean(r.plant_seconds for r in results),
        "plant_ms_per_sample": 1000.0 * plant_s / samples if samples else None,
    }


def fmt(value, digits: int = 2) -> str:
    """A cell: floats to ``digits`` places, None as a dash."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown(summary: list[dict], failures: list[dict], costs: dict, cold: float | None,
             info: dict, stand_in: bool, budget: int, spreads: dict) -> str:
    """The Markdown report: provenance, plants' costs, one table per plant, failures."""
    lines = ["# Foreign plants: the dlo planner on MuJoCo and PyElastica cables", ""]
    lines += [f"- {key}: {value}" for key, value in info.items()]
    lines += [f"- budget: {budget} samples at 0.5 mm (scaled by 0.5/increment)"]
    if stand_in:
        lines += ["- the installed dlo requires n_max and t_max: the rows without them ran with "
                  "the stand-in window 500/100 (5000/1000 at 0.05 mm)"]
    lines += ["", "## Goals", "",
              "Gripper poses (x, y, z mm, yaw rad), taught in order from (180, 0, 100, 0); "
              "the smallest MSE between two goals or a goal and the start shape, in mm^2:", ""]
    for goal_set, poses in harness.GOAL_POSES.items():
        spread = ", ".join(f"{plant} {fmt(spreads[(plant, goal_set)], 0)}"
                           for plant in PLANTS if (plant, goal_set) in spreads)
        lines.append(f"- {goal_set}: {poses}; {spread}")
    lines += ["", "## Plant cost", "", "| plant | construct (s) | ms per sample | steps per sample |",
              "|---|---|---|---|"]
    for plant, cost in costs.items():
        lines.append(f"| {plant} | {fmt(cost['construct_s'])} | {fmt(cost['per_sample_ms'])} | "
                     f"{fmt(cost['steps_per_sample'], 0)} |")
    if cold is not None:
        lines += ["", f"PyElastica's first plant in a fresh numba cache (its cold compilation "
                      f"included): {cold:.1f} s."]
    for plant in PLANTS:
        for goal_set in harness.GOAL_POSES:
            rows = [row for row in summary if row["plant"] == plant and row["goal_set"] == goal_set]
            if not rows:
                continue
            lines += ["", f"## {plant}, goal set {goal_set}", "",
                      "success: runs that reached every goal; samples to last goal (median of the "
                      "successes), samples (median of the successes, else of all runs), planner "
                      "and plant seconds (mean per run), plant ms per sample (over all runs).", "",
                      "| configuration | success | goals reached | samples to last goal | "
                      "samples | planner s | plant s | plant ms/sample |",
                      "|---|---|---|---|---|---|---|---|"]
            for row in rows:
                lines.append(
                    f"| {row['label']} | {row['successes']}/{row['runs']} | {row['goals_reached']} | "
                    f"{fmt(row['samples_to_last_goal'])} | {fmt(row['samples'])} | "
                    f"{fmt(row['planner_s'])} | {fmt(row['plant_s'])} | "
                    f"{fmt(row['plant_ms_per_sample'])} |")
    lines += ["", "## Failures", ""]
    if not failures:
        lines.append("None.")
    for failure in failures:
        lines.append(f"- {failure['plant']} {failure['goal_set']}, {failure['label']}"
                     f"{' seed ' + str(failure['seed']) if failure['seed'] else ''}: "
                     f"{failure['goals_reached']}/3 goals, {failure['samples']} samples, "
                     f"`{failure['failure_kind']}`: {failure['message']}")
    return "\n".join(lines) + "\n"


def goal_spread(goals: list[np.ndarray], start: np.ndarray) -> float:
    """The smallest MSE between two of the goals or a goal and the start shape."""
    shapes = [start] + list(goals)
    return min(dlo.mse(a, b) for i, a in enumerate(shapes) for b in shapes[i + 1:])


def main() -> None:
    """Parses the options, runs every configuration and writes the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/foreign-plants"))
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--plants", default=",".join(PLANTS))
    parser.add_argument("--goal-sets", default=",".join(harness.GOAL_POSES))
    parser.add_argument("--budget", type=int, default=10_000,
                        help="samples per run at 0.5 mm samples (scaled by 0.5/increment)")
    parser.add_argument("--no-cold-compile", action="store_true",
                        help="skip timing PyElastica's numba compilation in a fresh cache")
    args = parser.parse_args()
    plants = [p for p in args.plants.split(",") if p]
    goal_sets = [g for g in args.goal_sets.split(",") if g]
    stand_in = not harness.has_default_window()
    started = time.perf_counter()
    build = package_build()

    cold = None if args.no_cold_compile or "elastica" not in plants else cold_elastica_seconds()
    costs = {plant: plant_costs(plant) for plant in plants}
    print(f"plant costs {costs}, cold compile {cold}", flush=True)

    keys = [(plant, goal_set) for plant in plants for goal_set in goal_sets]
    with multiprocessing.Pool(args.processes) as pool:
        taught = dict(zip(keys, pool.starmap(taught_goals, keys)))
    spreads = {key: goal_spread(taught[key], PLANTS[key[0]]().points()) for key in keys}
    print(f"goals taught, spreads {spreads}", flush=True)

    jobs, specs = [], []
    for plant, goal_set in keys:
        for config in configurations(plant, args.seeds, stand_in):
            factory = functools.partial(PLANTS[plant], **config.plant_options)
            for seed in config.seeds:
                options = dict(config.run_options, seed=seed)
                options["max_samples_total"] = budget_for(options, args.budget)
                jobs.append((plant, goal_set, config.label, seed))
                specs.append((factory, taught[(plant, goal_set)], options))
    # The longest runs first, for an even load; the results go back in table order.
    order = sorted(range(len(specs)),
                   key=lambda i: -specs[i][2]["max_samples_total"] * (2 if jobs[i][0] == "elastica" else 1))
    print(f"{len(specs)} runs on {args.processes} processes", flush=True)
    done = harness.run_many([specs[i] for i in order], args.processes)
    results = [None] * len(specs)
    for i, result in zip(order, done):
        results[i] = result

    args.out.mkdir(parents=True, exist_ok=True)
    run_rows, failures = [], []
    for (plant, goal_set, label, seed), result in zip(jobs, results):
        row = {"plant": plant, "goal_set": goal_set, "label": label, "seed": seed}
        row.update({k: v for k, v in dataclasses.asdict(result).items()
                    if k not in ("final_mse", "true_mse")})
        row["final_mse"] = ";".join(fmt(v, 4) for v in result.final_mse)
        row["true_mse"] = ";".join(fmt(v, 4) for v in result.true_mse)
        run_rows.append(row)
        if not result.success:
            failures.append(row)
    with open(args.out / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(run_rows[0]))
        writer.writeheader()
        writer.writerows(run_rows)

    summary = []
    for plant, goal_set in keys:
        for config in configurations(plant, args.seeds, stand_in):
            mine = [r for (p, g, label, _), r in zip(jobs, results)
                    if (p, g, label) == (plant, goal_set, config.label)]
            summary.append({"plant": plant, "goal_set": goal_set, "label": config.label,
                            **row_fields(mine)})
    with open(args.out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    info = provenance(build)
    info["wall_s"] = f"{time.perf_counter() - started:.0f}"
    report = markdown(summary, failures, costs, cold, info, stand_in, args.budget, spreads)
    (args.out / "summary.md").write_text(report)
    print(report)


if __name__ == "__main__":
    main()
