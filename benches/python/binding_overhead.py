#!/usr/bin/env python3
"""What the Python package costs beyond the Rust code it calls.

Times, through the installed `dlo` package, the two cases of the criterion bench
benches/benches/python_binding.rs on the same closed-form data (N_t = 85, m = 4):

  * a whole planner run on the linear plant c = A r: the time spent in
    `Planner.step` calls only (the numpy plant is not timed), per step;
  * `dlo.fit(dR, dC)` at n = 5000: reading the arrays, recording every sample,
    one refit, and the model back as an array. As criterion warms up before it
    measures, so does the script: one second of untimed calls first, which takes
    the first call's page faults (the window's memory touched for the first time)
    and outlasts the spin of numpy's BLAS threads after building `dC` (about
    0.2 s, on the core the fit would otherwise have to itself).

and, when the bench's criterion estimates exist
($CARGO_TARGET_DIR/criterion/python_binding/..., target/ by default; run
`cargo bench -p dlo-benches --bench python_binding` first), prints the Rust
figures beside them and the differences.

Usage (from the workspace root, with the package installed):
    python benches/python/binding_overhead.py [--runs 20]
"""

import argparse
import json
import os
import pathlib
import statistics
import time

import numpy as np

import dlo

M, NT = 4, 85


def jacobian():
    """The bench's cable-like forward Jacobian (d x 4), closed form."""
    d = 3 * NT
    rows = np.arange(d)[:, None]
    k = np.arange(M)[None, :]
    p, i = rows // 3, rows % 3
    t = p / (NT - 1)
    w = (1.0 - t) ** 2
    a = 0.1 * np.sin(1.0 + rows + 7.0 * k)
    a = a + np.where(k == i, w, 0.0)
    a = a - np.where((k == 3) & (i == 0), 200.0 * t * w, 0.0)
    a = a + np.where((k == 3) & (i == 1), 100.0 * t * w, 0.0)
    return a


def planner(a):
    goals = [a @ np.array(r) for r in ([10.0, -5.0, 3.0, 0.05], [-4.0, 6.0, 8.0, -0.03])]
    paths = [[[1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 0.01]]]
    config = dlo.PlannerConfig(
        [g.reshape(NT, 3) for g in goals], [1e-3, 1e-3], paths,
        n_max=2000, t_max=1000, sample_increment=0.05, step_bound=5.0,
    )
    return dlo.Planner(config)


def run(a):
    """One run to the end: (seconds in step calls, steps)."""
    p = planner(a)
    r = np.zeros(M)
    spent, steps = 0.0, 0
    clock = time.perf_counter
    while True:
        points = (a @ r).reshape(NT, 3)
        start = clock()
        command = p.step(points, r)
        spent += clock() - start
        steps += 1
        if command.kind == "move":
            r = r + command.dr
        elif command.kind == "done":
            return spent, steps
        elif command.kind == "failed":
            raise RuntimeError(command.message)


def samples(a, n):
    k = np.arange(n, dtype=float)[:, None]
    dr = np.hstack([
        0.05 * np.sin(0.7 * k + 0.3),
        0.05 * np.sin(1.3 * k + 1.1),
        0.05 * np.sin(2.9 * k + 0.2),
        5e-4 * np.sin(0.37 * k + 2.0),
    ])
    d = 3 * NT
    index = np.arange(n * d, dtype=float).reshape(n, d)
    x = index * 0.6180339887498949  # a golden-ratio (Weyl) sequence: full-rank noise
    dc = dr @ a.T + 1e-3 * ((x - np.floor(x)) - 0.5)
    return dr, dc


def criterion(case, estimate="mean"):
    """The bench's criterion estimate (`mean` or `median`) of `case` in seconds."""
    root = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", "target"))
    path = root / "criterion" / "python_binding" / case / "new" / "estimates.json"
    if not path.exists():
        return None
    return json.loads(path.read_text())[estimate]["point_estimate"] * 1e-9


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    a = jacobian()

    runs = [run(a) for _ in range(args.runs)]
    steps = runs[0][1]
    per_step = statistics.median(s for s, _ in runs) / steps
    rust_run = criterion("planner_run_nt85")
    print(f"planner run: {steps} steps; Python step {per_step * 1e6:.2f} us")
    if rust_run is not None:
        rust_step = rust_run / steps
        print(f"  Rust step {rust_step * 1e6:.2f} us (criterion mean of a run / {steps});"
              f" Python costs {(per_step - rust_step) * 1e6:+.2f} us per call beyond it")

    n = 5000
    dr, dc = samples(a, n)
    warm_up = time.perf_counter() + 1.0
    while time.perf_counter() < warm_up:
        dlo.fit(dr, dc)
    times = []
    for _ in range(max(3, args.runs // 2)):
        start = time.perf_counter()
        dlo.fit(dr, dc)
        times.append(time.perf_counter() - start)
    fit_s = statistics.median(times)
    print(f"fit n = {n}, N_t = {NT}: Python {fit_s * 1e3:.2f} ms (median of {len(times)})")
    rust_fit = criterion("fit_n5000_nt85")
    if rust_fit is not None:
        rust_median = criterion("fit_n5000_nt85", "median")
        print(f"  Rust record + refit {rust_fit * 1e3:.2f} ms (criterion mean; median"
              f" {rust_median * 1e3:.2f}); Python / Rust = {fit_s / rust_fit:.3f}"
              f" (against the median {fit_s / rust_median:.3f})")


if __name__ == "__main__":
    main()
