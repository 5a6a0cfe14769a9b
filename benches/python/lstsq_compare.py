#!/usr/bin/env python3
"""Compare the Rust estimators' refit time with numpy's least squares.

Generates the same kind of data as benches/benches/refit.rs (a cable-like
forward Jacobian of rank 4, gripper increments of ~0.05 mm / 5e-4 rad per tick,
1e-3 mm noise on dc; numpy's own seeded generator, so the numbers are not
bit-identical to the Rust data, only of the same structure and size), times

  * numpy.linalg.lstsq(X, Y)            -> G^T directly (min-norm, LAPACK gelsd)
  * forward-then-pinv                   -> A^T = lstsq(Y, X), G = pinv(A)

and, in the same run, the Rust benchmarks `refit/inverse-ls` (the default,
certified route), `refit/inverse-ls-eigenvalues` (the same data through the
eigenvalue route, where the case exists) and `refit/forward-ls` at the matching
sizes (it runs `cargo bench` for exactly those cases, then reads criterion's
$CARGO_TARGET_DIR/criterion/.../new/estimates.json, target/ by default), and
prints the ratios.

numpy is timed twice: with its default BLAS threads (the reference machine's
2 cores) and limited to 1 thread (threadpoolctl), since the Rust estimators are
single-threaded.

OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE: some machines here set them to work around
old OpenBLAS bugs; they slow a current numpy. For a fair benchmark this script
re-executes itself once with both removed from its environment (for this
command only) and says so; pass --keep-openblas-env to keep them.

Usage (from the workspace root):
    python3 benches/python/lstsq_compare.py            # runs cargo bench too
    python3 benches/python/lstsq_compare.py --no-cargo # reuse existing criterion JSON
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

OPENBLAS_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
CASES = [(5000, 85), (1000, 48)]  # (n, N_t)
M = 4
ROOT = Path(__file__).resolve().parents[2]


def maybe_reexec(keep: bool) -> None:
    present = [v for v in OPENBLAS_VARS if v in os.environ]
    if keep or not present:
        return
    env = {k: v for k, v in os.environ.items() if k not in OPENBLAS_VARS}
    env["LSTSQ_COMPARE_REEXEC"] = ",".join(f"{v}={os.environ[v]}" for v in present)
    os.execve(sys.executable, [sys.executable, *sys.argv], env)


def cable_data(rng, n: int, nt: int):
    import numpy as np

    d = 3 * nt
    a = np.zeros((d, M))
    t = np.arange(nt) / (nt - 1)
    w = (1.0 - t) ** 2
    for i in range(3):
        a[i::3, i] = w
    a += 0.1 * rng.uniform(-1, 1, size=(d, M))
    a[0::3, 3] += -200.0 * t * w
    a[1::3, 3] += 100.0 * t * w
    scale = np.array([0.05, 0.05, 0.05, 5e-4])
    y = rng.uniform(-1, 1, size=(n, M)) * scale  # dR, n x m
    x = y @ a.T + 1e-3 * rng.uniform(-1, 1, size=(n, d))  # dC, n x d
    return x, y


def median_time(fn, reps: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def time_numpy(x, y, reps: int):
    import numpy as np

    def direct():
        return np.linalg.lstsq(x, y, rcond=None)[0]

    def forward_pinv():
        at = np.linalg.lstsq(y, x, rcond=None)[0]  # m x d = A^T
        return np.linalg.pinv(at.T)

    return median_time(direct, reps), median_time(forward_pinv, reps)


def target_dir() -> Path:
    env = os.environ.get("CARGO_TARGET_DIR")
    if not env:
        return ROOT / "target"
    path = Path(env)
    return path if path.is_absolute() else ROOT / path


def run_cargo(cases) -> None:
    ids = "|".join(f"n{n}_nt{nt}" for n, nt in cases)
    filt = f"refit/(inverse-ls|inverse-ls-eigenvalues|forward-ls)/({ids})$"
    cmd = [
        "cargo", "bench", "-p", "dlo-benches", "--bench", "refit", "--",
        "--warm-up-time", "1", "--measurement-time", "3", filt,
    ]
    print("running:", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def criterion_median(name: str, n: int, nt: int) -> float | None:
    path = target_dir() / "criterion" / "refit" / name / f"n{n}_nt{nt}" / "new" / "estimates.json"
    if not path.exists():
        return None
    est = json.loads(path.read_text())
    return est["median"]["point_estimate"] * 1e-9  # ns -> s


def fmt(t: float | None) -> str:
    if t is None:
        return "n/a"
    if t >= 1e-3:
        return f"{t * 1e3:.2f} ms"
    return f"{t * 1e6:.1f} us"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-cargo", action="store_true", help="do not run cargo bench; read existing JSON")
    ap.add_argument("--keep-openblas-env", action="store_true", help="keep OPENBLAS_CORETYPE/L2_SIZE")
    ap.add_argument("--reps", type=int, default=7, help="numpy repetitions per case (median)")
    args = ap.parse_args()
    maybe_reexec(args.keep_openblas_env)

    import numpy as np

    removed = os.environ.get("LSTSQ_COMPARE_REEXEC")
    if removed:
        print(f"note: re-executed without {removed} (fair numpy timing)")
    else:
        present = [v for v in OPENBLAS_VARS if v in os.environ]
        print("note: OPENBLAS env vars:", present if present else "none set")
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:  # pragma: no cover
        threadpool_info = None
        threadpool_limits = None
    if threadpool_info is not None:
        for info in threadpool_info():
            print(
                f"blas: {info.get('internal_api')} {info.get('version')} "
                f"threads={info.get('num_threads')} arch={info.get('architecture')}"
            )
    print(f"numpy {np.__version__}")

    if not args.no_cargo:
        run_cargo(CASES)

    rng = np.random.default_rng(42)
    rows = []
    for n, nt in CASES:
        x, y = cable_data(rng, n, nt)
        direct, fwd = time_numpy(x, y, args.reps)
        if threadpool_limits is not None:
            with threadpool_limits(limits=1):
                direct1, fwd1 = time_numpy(x, y, args.reps)
        else:
            direct1 = fwd1 = None
        inv_rs = criterion_median("inverse-ls", n, nt)
        eig_rs = criterion_median("inverse-ls-eigenvalues", n, nt)
        fwd_rs = criterion_median("forward-ls", n, nt)
        rows.append((n, nt, direct, direct1, fwd, fwd1, inv_rs, eig_rs, fwd_rs))

    def ratio(num, num1, den):
        return f"{num / den:.0f}x ({num1 / den:.0f}x)" if den and num1 else "n/a"

    print()
    print("| n | N_t | numpy lstsq (default threads / 1 thread) | numpy forward+pinv (default / 1) "
          "| Rust inverse-ls refit (certified) | Rust inverse-ls, eigenvalue route | Rust forward-ls refit "
          "| lstsq / inverse-ls | lstsq / eigenvalue route | forward+pinv / forward-ls |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, nt, direct, direct1, fwd, fwd1, inv_rs, eig_rs, fwd_rs in rows:
        print(
            f"| {n} | {nt} | {fmt(direct)} / {fmt(direct1)} | {fmt(fwd)} / {fmt(fwd1)} "
            f"| {fmt(inv_rs)} | {fmt(eig_rs)} | {fmt(fwd_rs)} | {ratio(direct, direct1, inv_rs)} "
            f"| {ratio(direct, direct1, eig_rs)} | {ratio(fwd, fwd1, fwd_rs)} |"
        )
    print()
    print("Ratios: numpy default threads (numpy single thread) over the Rust single-threaded refit.")
    print("The eigenvalue-route case exists at n = 5000 only (refit/inverse-ls-eigenvalues).")
    print("The Rust refit excludes the per-sample statistic updates (see the push bench).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
