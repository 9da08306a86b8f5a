"""Quickstart: one simulation of the paper's tuning on the step reference,
its metrics, and (if matplotlib is installed) a figure of the tracking
errors.

    pip install .            # from the repository root
    python examples/python/quickstart.py [figure.png]

Run from the repository root (the reference, data/steps.csv, and the
configuration, experiments/paper.toml, are relative paths, as for the CLI).
"""

import sys

import numpy as np

import puma_mpc as pm

run = pm.simulate(config="experiments/paper.toml", ref="data/steps.csv")
print(run)

s = run.summary
print("joint   rms error [rad]   max |error| [rad]")
for j in range(6):
    print(f"{j + 1:>5}   {s['rms_error'][j]:>15.3e}   {s['max_abs_error'][j]:>17.3e}")
print(f"QP solve time median {s['qp_time_us']['median']:.1f} µs, {s['non_optimal_steps']} non-optimal")

# The same controller, driven from Python over the recorded run, gives the
# same torques bit for bit.
traj, ref = run.trajectory, run.reference
cols = lambda d, stem: np.column_stack([d[f"{stem}{j}"] for j in range(1, 7)])  # noqa: E731
controller = pm.Controller("experiments/paper.toml")
q, qr, qdr, qddr = cols(traj, "q"), cols(ref, "q"), cols(ref, "qd"), cols(ref, "qdd")
tau = np.array([controller.step(q[k], qr[k], qdr[k], qddr[k]) for k in range(len(q))])
print("Controller.step reproduces the run's torques:", np.array_equal(tau, cols(traj, "tau")))

try:
    import matplotlib

    if len(sys.argv) > 1:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("(install matplotlib for a figure)")
    sys.exit(0)

fig, ax = plt.subplots(figsize=(8, 4))
for j in range(1, 7):
    ax.plot(traj["t"], 1e3 * traj[f"e{j}"], label=f"joint {j}")
ax.set_xlabel("t [s]")
ax.set_ylabel("tracking error [mrad]")
ax.set_title("Predictive computed-torque control of the PUMA 560 (paper tuning)")
ax.legend(ncol=3)
fig.tight_layout()
if len(sys.argv) > 1:
    fig.savefig(sys.argv[1], dpi=120)
    print(f"figure in {sys.argv[1]}")
else:
    plt.show()
