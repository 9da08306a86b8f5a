"""puma_mpc.simulate against the CLI binary of the same checkout.

Bit for bit: every number of trajectory.csv and summary.json is compared by
its IEEE-754 bits (the CLI writes floats in Rust's shortest round-trip
form, which Python's float() reads back exactly), except the wall-clock
fields: the qp_us column, summary.json's qp_time_us and deadline_misses.
"""

from __future__ import annotations

import _thread
import signal
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest

import puma_mpc as pm
from conftest import REPO, bits, read_json, read_trajectory

WALL_CLOCK_SUMMARY = ("qp_time_us", "deadline_misses")

# Short runs that still exercise the seeded noise, the disturbance, the
# saturation, the soft output constraints and two outer loops.
CONFIGS = {
    "mpc-noise": """
[run]
duration = 3.0
[controller]
outer = "mpc"
[noise]
seed = 11
position_std = [1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4]
[disturbance]
kind = "step"
torque = [0.0, 2.0, 0.0, 0.0, 0.0, 0.0]
start = 1.0
""",
    "pd-saturated": """
[run]
duration = 2.5
[controller]
outer = "pd"
[saturation]
enabled = true
tau_max = [40.0, 40.0, 20.0, 5.0, 5.0, 5.0]
""",
}


@pytest.fixture(params=sorted(CONFIGS))
def case(request, tmp_path):
    """(configuration file, CLI run directory) of one case."""
    config = tmp_path / f"{request.param}.toml"
    config.write_text(CONFIGS[request.param])
    return config


def cli_run(cli, config: Path, ref: str | Path, out: Path) -> Path:
    cli("simulate", "--config", config, "--ref", ref, "--out", out)
    return out


def without_wall_clock(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK_SUMMARY}


def assert_trajectory_equals_csv(run: pm.Run, path: Path) -> None:
    header, rows = read_trajectory(path)
    traj = run.trajectory
    assert list(traj) == header
    assert run.samples == len(rows)
    for i, name in enumerate(header):
        column = [r[i] for r in rows]
        got = traj[name]
        assert len(got) == len(rows), name
        if name == "qp_status":
            assert list(got) == column
        elif name in ("qp_iters", "qp_active"):
            assert got.dtype == np.int64
            assert got.tolist() == [int(v) for v in column], name
        elif name == "qp_us":
            # Wall clock: only its presence and sign are comparable.
            assert np.all(got >= 0)
        else:
            want = np.array([float(v) for v in column])
            np.testing.assert_array_equal(bits(got), bits(want), err_msg=name)


def assert_summary_equals_json(run: pm.Run, path: Path) -> None:
    want = read_json(path)
    got = run.summary
    assert set(got) == set(want)
    assert without_wall_clock(got) == without_wall_clock(want)
    # Equality of floats is bitwise here except for -0.0 == 0.0; check the
    # per-joint metrics' bits too.
    for key in ("rms_error", "max_abs_error", "iae", "max_abs_u", "max_abs_tau"):
        np.testing.assert_array_equal(bits(got[key]), bits(want[key]), err_msg=key)


def test_simulate_equals_the_cli_on_the_same_files(cli, case, tmp_path):
    out = cli_run(cli, case, "data/steps.csv", tmp_path / "cli")
    run = pm.simulate(config=case, ref="data/steps.csv")
    assert run.diverged_at is None
    assert_trajectory_equals_csv(run, out / "trajectory.csv")
    assert_summary_equals_json(run, out / "summary.json")
    with open(out / "config.toml", "rb") as f:
        assert run.config == tomllib.load(f)


def test_save_writes_the_cli_files(cli, case, tmp_path):
    out = cli_run(cli, case, "data/steps.csv", tmp_path / "cli")
    run = pm.simulate(config=str(case), ref=Path("data/steps.csv"))
    saved = Path(run.save(tmp_path / "py"))
    assert saved == tmp_path / "py"
    assert sorted(p.name for p in saved.iterdir()) == sorted(p.name for p in out.iterdir())
    # config.toml and the figures (drawn from the same samples; no wall
    # clock in them) byte for byte.
    for name in ("config.toml", "tracking.png", "tracking.svg", "errors.png", "effort.png"):
        assert (saved / name).read_bytes() == (out / name).read_bytes(), name
    # trajectory.csv line for line but the qp_us column.
    header, ours = read_trajectory(saved / "trajectory.csv")
    _, theirs = read_trajectory(out / "trajectory.csv")
    qp_us = header.index("qp_us")
    strip = lambda rows: [r[:qp_us] + r[qp_us + 1 :] for r in rows]  # noqa: E731
    assert strip(ours) == strip(theirs)
    assert without_wall_clock(read_json(saved / "summary.json")) == without_wall_clock(
        read_json(out / "summary.json")
    )
    # An existing directory is replaced only with force=True.
    with pytest.raises(ValueError, match="exists"):
        run.save(saved)
    run.save(saved, force=True)


def test_a_dict_config_and_an_array_reference_equal_the_files(cli, case, tmp_path):
    out = cli_run(cli, case, "data/steps.csv", tmp_path / "cli")
    with open(case, "rb") as f:
        config = tomllib.load(f)
    with open(REPO / "data" / "steps.csv") as f:
        names = f.readline().strip().split(",")
    table = np.loadtxt(REPO / "data" / "steps.csv", delimiter=",", skiprows=1)
    for ref in (
        (table, names),
        {name: table[:, i] for i, name in enumerate(names)},
    ):
        run = pm.simulate(config=config, ref=ref)
        assert_trajectory_equals_csv(run, out / "trajectory.csv")
        want = read_json(out / "summary.json")
        got = run.summary
        # Only where the reference came from differs (its name, and the
        # SHA-256 a run pins of the file, or of the array's CSV text).
        assert got["config"]["reference"].pop("file") == "ref array"
        assert want["config"]["reference"].pop("file") == "data/steps.csv"
        got["config"]["reference"].pop("sha256", None)
        want["config"]["reference"].pop("sha256", None)
        assert without_wall_clock(got) == without_wall_clock(want)


def test_the_effective_config_and_the_sampled_reference_run_again(case):
    first = pm.simulate(config=case, ref="data/steps.csv")
    again = pm.simulate(config=first.config)
    ref = first.reference
    assert list(ref) == ["t"] + [f"{s}{j}" for s in ("q", "qd", "qdd") for j in range(1, 7)]
    np.testing.assert_array_equal(bits(ref["t"]), bits(first.trajectory["t"]))
    np.testing.assert_array_equal(bits(ref["q3"]), bits(first.trajectory["qref3"]))
    # The sampled reference as a trajectory (interpolated between its
    # knots, which are the sample times) reproduces the run.
    from_samples = pm.simulate(config=first.config, ref=ref)
    for run in (again, from_samples):
        for name, column in first.trajectory.items():
            if name != "qp_us":
                if column.dtype.kind == "f":
                    np.testing.assert_array_equal(bits(run.trajectory[name]), bits(column), err_msg=name)
                else:
                    np.testing.assert_array_equal(run.trajectory[name], column, err_msg=name)


def test_defaults_are_the_cli_defaults(cli, tmp_path):
    out = tmp_path / "cli"
    cli("simulate", "--out", out)
    run = pm.simulate()
    assert run.samples == 1001
    assert_trajectory_equals_csv(run, out / "trajectory.csv")
    assert_summary_equals_json(run, out / "summary.json")
    assert run.trajectory is run.trajectory
    assert "samples=1001" in repr(run)


def test_simulate_releases_the_gil(tmp_path):
    config = tmp_path / "long.toml"
    config.write_text("[run]\nduration = 20.0\n[controller]\nouter = \"mpc\"\n")
    counter = 0
    done = threading.Event()

    def count():
        nonlocal counter
        while not done.is_set():
            counter += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        before = counter
        run = pm.simulate(config=config)
        during = counter - before
    finally:
        done.set()
        t.join()
    assert run.samples == 2001
    # Without the GIL released the counting thread would get only the
    # interpreter's switch intervals (5 ms) at the call's boundaries.
    assert during > 10_000, during


def test_ctrl_c_stops_a_long_simulation(tmp_path):
    config = tmp_path / "very-long.toml"
    # 10⁵ s at h = 10 ms: 10⁷ samples, minutes of work.
    config.write_text("[run]\nduration = 100000.0\n[controller]\nouter = \"pd\"\n")
    # interrupt_main does nothing while SIGINT is ignored, as it is in a
    # process a script started in the background (bash ignores SIGINT for
    # its asynchronous commands; .ci/run runs these tests beside the Rust
    # ones): Python's own handler, as in a terminal, for this test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.5, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            pm.simulate(config=config)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
