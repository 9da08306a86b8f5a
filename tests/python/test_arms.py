"""Arms other than the built-in PUMA 560 through the package: the Franka
Panda of experiments/panda.toml (a URDF, seven joints, so a 21-state
augmented model and 42 moves) simulated from Python equals the CLI bit for
bit, and its Controller replays the run's torques bit for bit."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import puma_mpc as pm
from conftest import bits
from test_simulate import assert_summary_equals_json, assert_trajectory_equals_csv

PANDA = "experiments/panda.toml"
N = 7


@pytest.fixture
def panda_config(tmp_path):
    """experiments/panda.toml cut to 2 s (with the joints' noise-free
    default plant, so the measured angles are the true ones)."""
    with open(PANDA, "rb") as f:
        config = tomllib.load(f)
    config["run"]["duration"] = 2.0
    path = tmp_path / "panda.toml"
    lines = []
    for table, fields in config.items():
        lines.append(f"[{table}]")
        for key, value in fields.items():
            lines.append(f"{key} = {value!r}".replace("'", '"'))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_panda_from_python_equals_the_cli(cli, panda_config, tmp_path):
    out = tmp_path / "cli"
    cli("simulate", "--config", panda_config, "--out", out)
    run = pm.simulate(config=panda_config)
    assert run.diverged_at is None
    assert [k for k in run.trajectory if k.startswith("tau")] == [f"tau{j}" for j in range(1, N + 1)]
    assert len(run.summary["rms_error"]) == N
    assert_trajectory_equals_csv(run, out / "trajectory.csv")
    assert_summary_equals_json(run, out / "summary.json")


def test_the_panda_controller_replays_its_run(panda_config):
    run = pm.simulate(config=panda_config)
    traj, ref = run.trajectory, run.reference
    controller = pm.Controller(panda_config)
    assert controller.n == N

    def cols(d, stem):
        return np.column_stack([d[f"{stem}{j}"] for j in range(1, N + 1)])

    q, qref, qdref, qddref = cols(traj, "q"), cols(ref, "q"), cols(ref, "qd"), cols(ref, "qdd")
    tau = np.array([controller.step(q[k], qref[k], qdref[k], qddref[k]) for k in range(len(q))])
    assert tau.shape == (run.samples, N)
    np.testing.assert_array_equal(bits(tau), bits(cols(traj, "tau")))
    assert controller.record["qp_status"] is not None
    # A six-joint input to the seven-joint controller names the shape.
    with pytest.raises(ValueError, match=r"q: expected shape \(7,\), got \(6,\)"):
        controller.step(q[0][:6], qref[0], qdref[0], qddref[0])
