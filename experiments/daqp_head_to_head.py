#!/usr/bin/env python3
"""DAQP against the active-set solver on a torque-aware bench-qp export.

    python3 -m venv /tmp/daqp-venv && /tmp/daqp-venv/bin/pip install daqp numpy
    puma-mpc bench-qp --config experiments/torque_limits.toml --h 0.01 --p 150 \\
        --m 6 --steps 200 --export /tmp/qps
    /tmp/daqp-venv/bin/python experiments/daqp_head_to_head.py /tmp/qps

Each case directory of the export (`h{h}_p{p}_m{m}/`, with `index.json`) is
replayed through DAQP the way bench-qp's solve-only replay replays it through
our solvers (`solve_us_<solver>.npy`, src/experiments/bench_qp/solve_only.rs):

- one `daqp.Model` set up on the first sample (P, Ω with the first sample's
  torque rows, q, ω), then per sample its torque rows written into A and
  `update(A=, f=, bupper=)`, then `solve()`;
- warm-started: the previous solution's active set is handed over as the
  constraints' `sense` (1 = active; DAQP's own warm-start flag), as our
  solver keeps its working set;
- timed by DAQP's internal `solve_time` (its A update is not counted, which
  favours DAQP: ours includes the row update);
- the same number of passes as bench-qp (index.json's `timing_passes`,
  else 3), each from a fresh model; a sample's time is its minimum over
  them.

It prints, per case, DAQP's median / p99 / max next to ours from
`solve_us_*.npy` (and the whole controller step from `step_us_*.npy`), the
ratios, and how far each is from the reference θ (theta.npy). Run it on the
same machine in the same minute as the export (the machine's load moves
both). DAQP runs at its default settings unless `--primal-tol` is given.
"""

import argparse
import json
import pathlib
import sys

import numpy as np

try:
    import daqp
except ImportError:
    sys.exit("error: daqp is not installed (pip install daqp numpy)")


def case_dirs(root):
    root = pathlib.Path(root)
    if (root / "index.json").exists():
        return [root]
    dirs = sorted(p.parent for p in root.glob("*/index.json"))
    if not dirs:
        sys.exit(f"error: {root}: no index.json in it or in its subdirectories")
    return dirs


def stats(t):
    t = np.asarray(t, dtype=float)
    return np.median(t), np.percentile(t, 99), t.max()


def replay_daqp(d, passes, settings):
    """Per-sample DAQP solve times [µs] (minimum over passes), solutions and
    exit flags of the first pass, and the mean iterations."""
    idx = json.loads((d / "index.json").read_text())
    if not idx.get("torque_aware"):
        sys.exit(f"error: {d}: not a torque-aware export (no torque_rows)")
    P = np.load(d / "P.npy")
    A0 = np.load(d / "Omega.npy")
    rows = np.load(d / "Omega_torque.npy")
    q = np.load(d / "q.npy")
    omega = np.load(d / "omega.npy")
    first = idx["torque_rows"]["first_row"]
    nd = idx["torque_rows"]["rows"]
    steps, nr = omega.shape
    blower = np.full(nr, -1e30)
    times = np.full(steps, np.inf)
    x_all = np.zeros_like(q)
    flags = np.zeros(steps, dtype=int)
    iters = np.zeros(steps)
    for p in range(passes):
        model = daqp.Model()
        A = np.ascontiguousarray(A0.copy())
        A[first : first + nd] = rows[0]
        sense = np.zeros(nr, dtype=np.int32)
        model.setup(P, q[0], A, omega[0], blower, sense)
        if settings:
            s = model.settings
            s.update(settings)
            model.settings = s
        for k in range(steps):
            if k > 0:
                A[first : first + nd] = rows[k]
                model.update(A=A, f=q[k], bupper=omega[k], sense=sense)
            x, _fval, flag, info = model.solve()
            times[k] = min(times[k], info["solve_time"] * 1e6)
            lam = np.asarray(info["lam"])
            # The working set kept for the next sample: DAQP's warm start.
            sense = np.where(lam != 0.0, 1, 0).astype(np.int32)
            if p == 0:
                x_all[k] = x
                flags[k] = flag
                iters[k] = info["iterations"]
    return times, x_all, flags, iters.mean()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("export", help="a bench-qp --export directory, or one case of it")
    ap.add_argument("--passes", type=int, help="timed passes (default: the export's)")
    ap.add_argument("--primal-tol", type=float, help="DAQP's primal_tol (default: its own)")
    args = ap.parse_args()
    settings = {}
    if args.primal_tol is not None:
        settings["primal_tol"] = args.primal_tol
    for d in case_dirs(args.export):
        idx = json.loads((d / "index.json").read_text())
        passes = args.passes or idx.get("timing_passes") or 3
        theta = np.load(d / "theta.npy")
        t, x, flags, it = replay_daqp(d, passes, settings)
        c = idx["case"]
        print(
            f"{d.name}: h = {c['h']} s, p = {c['p']}, m = {c['m']}; {idx['n_var']} variables, "
            f"{idx['n_rows']} rows ({idx['torque_rows']['rows']} torque rows), "
            f"{len(t)} samples, per-sample minimum over {passes} passes"
        )
        print(f"  {'solver':<28} {'median':>8} {'p99':>8} {'max':>8}   [µs]   max|θ−θ_ref|")
        dm, dp, dx = stats(t)
        bad = int((flags != 1).sum())
        print(
            f"  {'daqp (solve_time, warm)':<28} {dm:8.2f} {dp:8.2f} {dx:8.2f}          "
            f"{np.abs(x - theta).max():.1e}  ({it:.1f} iterations on average"
            + (f", {bad} samples not optimal" if bad else "")
            + ")"
        )
        for f in sorted(d.glob("solve_us_*.npy")):
            name = f.stem[len("solve_us_") :]
            m_, p_, x_ = stats(np.load(f))
            print(
                f"  {name + ' (solve-only)':<28} {m_:8.2f} {p_:8.2f} {x_:8.2f}   "
                f"ratio to daqp: median {m_ / dm:.2f}, max {x_ / dx:.2f}"
            )
            step = d / f"step_us_{name}.npy"
            if step.exists():
                sm, sp, sx = stats(np.load(step))
                print(f"  {name + ' (whole step)':<28} {sm:8.2f} {sp:8.2f} {sx:8.2f}")


if __name__ == "__main__":
    main()
