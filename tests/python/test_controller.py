"""puma_mpc.Controller driven over recorded runs reproduces their torques
bit for bit: the controller's inputs at each sample are the run's measured
angles (the true angles: these runs have no sensor noise) and the
reference at the sample, which ``Run.reference`` gives (and a trajectory
reference file holds exactly at its knots)."""

from __future__ import annotations

import numpy as np
import pytest

import puma_mpc as pm
from conftest import bits, read_trajectory

N = 6
CONFIGS = {
    "mpc": "[run]\nduration = 3.0\n",
    "mpc-hard": "[run]\nduration = 2.0\n[constraints]\nz_hardness = \"hard\"\nz_min = [-0.05, -0.05, -0.05, -0.05, -0.05, -0.05]\nz_max = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]\n",
    "lqr": "[run]\nduration = 2.0\n[controller]\nouter = \"lqr\"\n",
    "pid-raw": "[run]\nduration = 2.0\n[controller]\nouter = \"pid\"\nestimator = \"raw\"\n",
}


def columns(d: dict, stem: str) -> np.ndarray:
    return np.column_stack([d[f"{stem}{j}"] for j in range(1, N + 1)])


@pytest.fixture(params=sorted(CONFIGS))
def config(request, tmp_path):
    path = tmp_path / f"{request.param}.toml"
    path.write_text(CONFIGS[request.param])
    return path


def drive(controller: pm.Controller, q, qref, qdref, qddref):
    """τ, u, QP status and iterations of every sample."""
    taus, us, status, iters = [], [], [], []
    for k in range(len(q)):
        taus.append(controller.step(q[k], qref[k], qdref[k], qddref[k]))
        rec = controller.record
        us.append(rec["u"])
        status.append(rec["qp_status"] or "none")
        iters.append(rec["qp_iters"])
    return np.array(taus), np.array(us), status, iters


def test_step_reproduces_a_simulated_run(config):
    run = pm.simulate(config=config, ref="data/steps.csv")
    traj, ref = run.trajectory, run.reference
    controller = pm.Controller(config)
    assert controller.h == run.config["run"]["h"] and controller.n == N
    assert controller.record is None
    inputs = (columns(traj, "q"), columns(ref, "q"), columns(ref, "qd"), columns(ref, "qdd"))
    tau, u, status, iters = drive(controller, *inputs)
    np.testing.assert_array_equal(bits(tau), bits(columns(traj, "tau")))
    np.testing.assert_array_equal(bits(u), bits(columns(traj, "u")))
    assert status == list(traj["qp_status"])
    assert iters == traj["qp_iters"].tolist()
    # reset() starts again: the same torques once more.
    controller.reset()
    assert controller.record is None
    again, *_ = drive(controller, *inputs)
    np.testing.assert_array_equal(bits(again), bits(tau))


def test_step_reproduces_the_cli_trajectory_csv(cli, tmp_path):
    # A trajectory reference at the sample times, so its values at each
    # sample are the file's own (the interpolation is exact at the knots).
    first = pm.simulate(config={"run": {"duration": 3.0}}, ref="data/steps.csv")
    ref = first.reference
    names = list(ref)
    table = np.column_stack([ref[n] for n in names])
    ref_file = tmp_path / "ref.csv"
    with open(ref_file, "w") as f:
        f.write(",".join(names) + "\n")
        for row in table:
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    config = tmp_path / "c.toml"
    config.write_text("[run]\nduration = 3.0\n")
    out = tmp_path / "cli"
    cli("simulate", "--config", config, "--ref", ref_file, "--out", out)
    header, rows = read_trajectory(out / "trajectory.csv")
    col = {h: np.array([float(r[i]) for r in rows]) for i, h in enumerate(header) if h != "qp_status"}
    controller = pm.Controller(config)
    tau, u, status, _ = drive(
        controller,
        columns(col, "q"),
        columns(ref, "q"),
        columns(ref, "qd"),
        columns(ref, "qdd"),
    )
    np.testing.assert_array_equal(bits(tau), bits(columns(col, "tau")))
    np.testing.assert_array_equal(bits(u), bits(columns(col, "u")))
    assert status == [r[header.index("qp_status")] for r in rows]


def test_the_record_holds_the_last_sample():
    controller = pm.Controller()
    q = np.array([0.0, 0.8, -3.1, 0.0, 0.8, 0.0])
    tau = controller.step(q, q + 0.01, np.zeros(6), np.zeros(6))
    rec = controller.record
    assert set(rec) == {
        "u",
        "tau",
        "qp_status",
        "qp_iters",
        "qp_active",
        "qp_active_rows",
        "qp_multipliers",
        "qp_us",
        "step_us",
        "fallback",
        "slack",
        "torque_active",
    }
    np.testing.assert_array_equal(rec["tau"], tau)
    assert rec["qp_status"] == "optimal" and not rec["fallback"]
    assert rec["qp_active"] == len(rec["qp_active_rows"]) == len(rec["qp_multipliers"])
    assert np.all(rec["qp_multipliers"] >= 0)
    assert rec["step_us"] >= rec["qp_us"] > 0
    # Without a QP.
    pd = pm.Controller({"controller": {"outer": "pd"}})
    pd.step(q, q, np.zeros(6), np.zeros(6))
    assert pd.record["qp_status"] is None and pd.record["qp_active"] == 0
    assert len(pd.record["qp_active_rows"]) == 0


def test_perfect_state_takes_the_measured_velocity():
    controller = pm.Controller({"controller": {"outer": "pd", "estimator": "perfect"}})
    q = np.array([0.0, 0.8, -3.1, 0.0, 0.8, 0.0])
    with pytest.raises(ValueError, match="qd"):
        controller.step(q, q, np.zeros(6), np.zeros(6))
    slow = controller.step(q, q, np.zeros(6), np.zeros(6), qd=np.zeros(6))
    fast = controller.step(q, q, np.zeros(6), np.zeros(6), qd=np.ones(6))
    # PD on ė = q̇_d − q̇: a different velocity, a different torque.
    assert not np.array_equal(slow, fast)
