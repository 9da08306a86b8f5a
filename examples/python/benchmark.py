"""What the Python binding costs: Controller.step against the Rust step,
QpSolver.solve against the Rust replay of the paper's exported QPs, and
Robot.rne per row. Medians; a measurement, not a test (nothing here
asserts a time).

    pip install .
    cargo build --release          # the CLI, for bench-qp's export
    python examples/python/benchmark.py [--json results.json]

Run from the repository root on an otherwise idle machine.

1. Controller.step: the paper's tuning (experiments/paper.toml), and the
   same with the PD outer loop (a short step, so less noise around the
   binding's own cost), over the first 3 s of data/steps.csv (301 samples, the reference from
   Run.reference), from a reset each repeat. Python loops Controller.step;
   the Rust side (puma_mpc._puma_mpc._rust_controller_loop, python/src/bench.rs)
   loops the same ControlLoop::step on the same inputs inside one call.
   Both are timed around the whole loop, repeats interleaved; the figure is
   the median over repeats of the mean per-step time, and the binding's
   cost is the difference.
2. QpSolver.solve: `puma-mpc bench-qp --h 0.01 --p 150 --m 6 --export`
   writes the QPs of the paper's closed loop (P, Omega, per-sample q and
   omega). They are replayed as bench-qp replays them: 5 passes, each
   from a cold start and warm-started after every optimal solve, each step
   timed alone, its time the minimum over the passes; the figure is the
   median over steps. Compared with (a) the same replay in Rust on the same
   arrays (puma_mpc._puma_mpc._rust_qp_replay: the solve alone through the same
   dense right-hand side) and (b) bench-qp's own replay (its
   step_us_active-set.npy: the controller's whole QP step, forming q and ω
   from the state included, with the controller's structured right-hand
   side).
3. Robot.rne on a (10 000, 6) array of random states: the median of 20
   calls, per row.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import puma_mpc as pm
from puma_mpc import _puma_mpc as _ext

REPO = Path(__file__).resolve().parents[2]
CONFIG = "experiments/paper.toml"


def cols(d: dict, stem: str) -> np.ndarray:
    return np.ascontiguousarray(np.column_stack([d[f"{stem}{j}"] for j in range(1, 7)]))


def bench_controller(outer: str = "mpc", repeats: int = 40) -> dict:
    config = pm.Controller(CONFIG).config
    config["controller"]["outer"] = outer
    config["run"]["duration"] = 3.0
    run = pm.simulate(config=config, ref="data/steps.csv")
    traj, ref = run.trajectory, run.reference
    q, qr, qdr, qddr = cols(traj, "q"), cols(ref, "q"), cols(ref, "qd"), cols(ref, "qdd")
    rows = [tuple(np.ascontiguousarray(a[k]) for a in (q, qr, qdr, qddr)) for k in range(len(q))]
    controller = pm.Controller(config)
    step = controller.step
    k = len(rows)
    py, rs, floor = [], [], []

    def nothing(a, b, c, d):
        return None

    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for a, b, c, d in rows:
            nothing(a, b, c, d)
        floor.append((time.perf_counter_ns() - t0) / k / 1e3)
        controller.reset()
        t0 = time.perf_counter_ns()
        for a, b, c, d in rows:
            step(a, b, c, d)
        py.append((time.perf_counter_ns() - t0) / k / 1e3)
        rs.extend(t / k * 1e6 for t in _ext._rust_controller_loop(config, q, qr, qdr, qddr, 1))
    py_med, rs_med = statistics.median(py), statistics.median(rs)
    return {
        "samples": k,
        "repeats": repeats,
        "python_step_us": py_med,
        "rust_step_us": rs_med,
        "binding_cost_us": py_med - rs_med,
        # The interpreter's own loop and call of a Python function of four
        # arguments: part of the binding's cost as a caller sees it.
        "python_loop_and_call_us": statistics.median(floor),
    }


def export_paper_qps(cli: Path, out: Path) -> Path:
    subprocess.run(
        [str(cli), "bench-qp", "--h", "0.01", "--p", "150", "--m", "6", "--solver", "active-set",
         "--config", CONFIG, "--ref", "data/steps.csv", "--out", str(out / "bench"),
         "--export", str(out / "export")],
        cwd=REPO, check=True, capture_output=True,
    )
    (case,) = [p for p in (out / "export").iterdir() if p.is_dir()]
    return case


def row_groups(case: Path, omega: np.ndarray) -> list[list[int]]:
    """The controller's row groups: per block of index.json, per joint
    (the joint whose columns the row touches)."""
    index = json.loads((case / "index.json").read_text())
    joint_of_col = {}
    for c in range(index["n_var"]):
        joint_of_col[c] = c % 6
    for s in index["variables"]["slacks"]:
        joint_of_col[s["column"]] = s["joint"] - 1
    groups = []
    for block in index["rows"]:
        by_joint: dict[int, list[int]] = {}
        for r in range(block["first_row"], block["first_row"] + block["rows"]):
            nz = np.flatnonzero(omega[r])
            by_joint.setdefault(joint_of_col[int(nz[0])] if len(nz) else 0, []).append(r)
        groups.extend(by_joint[j] for j in sorted(by_joint))
    return groups


def bench_qp(cli: Path, passes: int = 5) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        case = export_paper_qps(cli, Path(tmp))
        P = np.load(case / "P.npy")
        Omega = np.load(case / "Omega.npy")
        Q = np.load(case / "q.npy")
        B = np.load(case / "omega.npy")
        theta = np.load(case / "theta.npy")
        bench_qp_us = np.load(case / "step_us_active-set.npy")
        groups = row_groups(case, Omega)
    solver = pm.QpSolver(P, Omega, groups=groups)
    qs = [np.ascontiguousarray(r) for r in Q]
    bs = [np.ascontiguousarray(r) for r in B]
    best = np.full(len(qs), np.inf)
    worst_diff = 0.0
    for _ in range(passes):
        solver.reset()
        solve = solver.solve
        clock = time.perf_counter_ns
        for s in range(len(qs)):
            t0 = clock()
            x, info = solve(qs[s], bs[s])
            t = clock() - t0
            best[s] = min(best[s], t / 1e3)
        worst_diff = max(worst_diff, float(np.abs(x - theta[-1]).max()))
    rust_best, status = _ext._rust_qp_replay(P, Omega, groups, Q, B, passes)
    py_med = float(np.median(best))
    rs_med = float(np.median(rust_best)) * 1e6
    bq_med = float(np.median(bench_qp_us))
    return {
        "steps": len(qs),
        "n_var": int(P.shape[0]),
        "n_rows": int(Omega.shape[0]),
        "parts": solver.n_parts,
        "passes": passes,
        "python_solve_us": py_med,
        "rust_replay_same_arrays_us": rs_med,
        "bench_qp_replay_step_us": bq_med,
        "ratio_to_rust_same_arrays": py_med / rs_med,
        "ratio_to_bench_qp": py_med / bq_med,
        "all_optimal": all(s == "optimal" for s in status),
    }


def bench_rne(rows: int = 10_000, repeats: int = 20) -> dict:
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-2, 2, (rows, 6)) for _ in range(3))
    robot = pm.Robot()
    robot.rne(q, qd, qdd)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        robot.rne(q, qd, qdd)
        times.append((time.perf_counter_ns() - t0) / rows / 1e3)
    return {"rows": rows, "repeats": repeats, "us_per_row": statistics.median(times)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--repeats", type=int, default=1, help="run everything this many times")
    ap.add_argument("--cli", type=Path, default=Path(os.environ.get("PUMA_MPC_CLI", REPO / "target/release/puma-mpc")))
    args = ap.parse_args()
    os.chdir(REPO)
    for _ in range(args.repeats - 1):
        report(run_all(args))
    results = run_all(args)
    report(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


def run_all(args) -> dict:
    return {
        "controller_step": bench_controller("mpc"),
        "controller_step_pd": bench_controller("pd"),
        "qp_solve": bench_qp(args.cli),
        "robot_rne": bench_rne(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "puma_mpc": pm.__version__,
        "load_average": os.getloadavg(),
    }


def report(results: dict) -> None:
    c, qp, rne = results["controller_step"], results["qp_solve"], results["robot_rne"]
    print(f"Controller.step  median {c['python_step_us']:.2f} µs per step, Rust step {c['rust_step_us']:.2f} µs: "
          f"the binding adds {c['binding_cost_us']:.2f} µs (target ≤ 1.5 µs), of which the interpreter's "
          f"loop and call {c['python_loop_and_call_us']:.2f} µs")
    d = results["controller_step_pd"]
    print(f"  (the PD outer loop, whose step is short: {d['python_step_us']:.2f} µs against {d['rust_step_us']:.2f} µs, "
          f"{d['binding_cost_us']:.2f} µs more)")
    print(f"QpSolver.solve   median {qp['python_solve_us']:.2f} µs per QP ({qp['steps']} paper QPs, {qp['n_var']} variables, "
          f"{qp['n_rows']} rows); Rust replay of the same arrays {qp['rust_replay_same_arrays_us']:.2f} µs "
          f"(×{qp['ratio_to_rust_same_arrays']:.2f}); bench-qp's replay step {qp['bench_qp_replay_step_us']:.2f} µs "
          f"(×{qp['ratio_to_bench_qp']:.2f}, target ≤ 1.3)")
    print(f"Robot.rne        median {rne['us_per_row']:.3f} µs per row on ({rne['rows']}, 6) (target ≤ 1 µs)")
    print(f"(load average {', '.join(f'{v:.1f}' for v in results['load_average'])})")


if __name__ == "__main__":
    main()
