"""Every shipped configuration in experiments/ replays through
``puma_mpc.Controller`` bit for bit (issue 33, items 7 and 9).

A replay gives the controller, sample by sample, what ``simulate`` gave
it: the measured angles (the run's ``q``: no shipped configuration has
sensor noise), the reference at the sample and the reference ahead
(``preview=``, which an MPC with torque limits bounds its torque along),
and, for the perfect-state estimator, the measured velocities
(``Run.velocities``). Its torques must be the run's, bit for bit.

Each file of experiments/ is either replayed here or named in
``NOT_RUN_CONFIGURATIONS`` with the reason, so a new file is replayed (or
explained) as soon as it ships. Runs are shortened to ``DURATION`` by a
layered configuration, as ``--config FILE --config short.toml`` would;
``STAND_INS`` adds what a file leaves to the robot it drives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import puma_mpc as pm
from conftest import REPO, bits

EXPERIMENTS = REPO / "experiments"

# Long enough for every configuration's first move and for torque_limits'
# first torque-bound sample (t = 0.26 s, where a replay without the
# preview first differed, by up to 111.6 N·m), short enough to keep the
# suite fast (1000 samples at h = 1 ms).
DURATION = 1.0

# Files of experiments/ that are not a run's configuration, and why they
# cannot be replayed.
NOT_RUN_CONFIGURATIONS = {
    "tune-paper.toml": "a tune grid (puma-mpc tune --grid), not a run configuration; its base paper.toml is replayed",
    "tune-robust.toml": "a tune grid over scenarios/lab.toml, not a run configuration; robust.toml is its tuned point and is replayed",
    "tune-robust-fast.toml": "a tune grid over scenarios/lab.toml, not a run configuration; robust-fast.toml is replayed",
    "scenarios/lab.toml": "a scenario set (simulate --scenarios): plants, not a controller; the Python simulate runs one plant",
    "scenarios/unseen.toml": "a scenario set (simulate --scenarios): plants, not a controller; the Python simulate runs one plant",
    "scenarios/unknown-arm.toml": "a scenario set (simulate --scenarios): plants, not a controller; the Python simulate runs one plant",
}

# Layered after a file whose arm comes from the robot. fr3.toml has no
# [robot] urdf: the FR3 serves its URDF over the FCI (run-hw --robot
# franka://, docs/franka.md), and none ships, so it is replayed on the
# Panda's (the FR3's predecessor: seven joints, the same link8 tip
# convention), which keeps all of its controller: h = 1 ms, the PID, the
# perfect-state estimator on the measured velocities, its friction model.
STAND_INS = {
    "fr3.toml": '[robot]\nurdf = "data/robots/panda.urdf"\ntip = "panda_link8"\n',
    "fr3-mpc.toml": '[robot]\nurdf = "data/robots/panda.urdf"\ntip = "panda_link8"\n',
}

# The perfect-state estimator with the MPC as well (no shipped file has
# it): the plain MPC takes the measured rate, the torque-aware one bounds
# its torque at it too.
PERFECT_STATE = '[controller]\nestimator = "perfect"\n'
VARIANTS = {
    "paper.toml+perfect": ("paper.toml", PERFECT_STATE),
    "torque_limits.toml+perfect": ("torque_limits.toml", PERFECT_STATE),
}


def shipped() -> list[str]:
    return sorted(str(p.relative_to(EXPERIMENTS)) for p in EXPERIMENTS.rglob("*.toml"))


REPLAYED = [name for name in shipped() if name not in NOT_RUN_CONFIGURATIONS]


def test_every_shipped_file_is_replayed_or_says_why_not():
    files = set(shipped())
    assert set(NOT_RUN_CONFIGURATIONS) <= files, "a listed file is gone"
    # The configurations the issue names are among the replayed.
    for name in ("torque_limits.toml", "fr3.toml", "paper.toml"):
        assert name in REPLAYED
    assert len(REPLAYED) >= 13, REPLAYED


def joint_columns(d: dict, stem: str, n: int) -> np.ndarray:
    return np.column_stack([d[f"{stem}{j}"] for j in range(1, n + 1)])


def replay(controller: pm.Controller, run: pm.Run, *, with_preview: bool = True) -> np.ndarray:
    """The torques of ``controller`` driven over ``run``'s samples."""
    n = controller.n
    q = joint_columns(run.trajectory, "q", n)
    ref = run.reference
    # One row per sample: q1..qn, qd1..qdn, qdd1..qddn, as preview= takes it.
    table = np.hstack([joint_columns(ref, stem, n) for stem in ("q", "qd", "qdd")])
    qd = None
    if controller.config["controller"]["estimator"] == "perfect":
        qd = joint_columns(run.velocities, "qd", n)
    ahead = controller.lookahead
    taus = np.empty_like(q)
    for k in range(len(q)):
        row = table[k]
        taus[k] = controller.step(
            q[k],
            row[:n],
            row[n : 2 * n],
            row[2 * n :],
            qd=None if qd is None else qd[k],
            preview=table[k + 1 : k + 1 + ahead] if with_preview else None,
        )
    return taus


@pytest.fixture
def short(tmp_path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f"[run]\nduration = {DURATION}\n")
    return path


def layered(name: str, short: Path, extra: str | None = None) -> list[Path]:
    """``name``'s configuration, shortened, with its stand-in and ``extra``."""
    config = [EXPERIMENTS / name, short]
    for i, text in enumerate(t for t in (STAND_INS.get(name), extra) if t):
        path = short.with_name(f"layer{i}.toml")
        path.write_text(text)
        config.append(path)
    return config


@pytest.mark.parametrize("name", REPLAYED + sorted(VARIANTS))
def test_a_shipped_configuration_replays_bit_for_bit(name, short):
    file, extra = VARIANTS.get(name, (name, None))
    config = layered(file, short, extra)
    controller = pm.Controller(config)
    effective = controller.config
    # What a replay needs from the run, checked rather than assumed: the
    # controller's angles are the run's q (no sensor noise), its torques
    # are the applied ones (no saturation clipping them after it).
    noise = effective.get("noise", {})
    assert not np.any(noise.get("position_std", 0.0)), f"{name}: sensor noise; trajectory q is not what the controller measured"
    assert not np.any(noise.get("encoder_resolution", 0.0)), f"{name}: quantised angles; trajectory q is not what the controller measured"
    assert not effective.get("saturation", {}).get("enabled", False), f"{name}: saturation clips the torques after the controller"

    run = pm.simulate(config=config)
    assert run.diverged_at is None and run.samples == round(DURATION / controller.h) + 1
    tau = replay(controller, run)
    want = joint_columns(run.trajectory, "tau", controller.n)
    np.testing.assert_array_equal(bits(tau), bits(want), err_msg=name)

    torque_aware = effective["torque"]["enabled"] and effective["controller"]["outer"] == "mpc"
    delay = effective["controller"].get("input_delay", 0) if effective["controller"]["outer"] == "mpc" else 0
    assert controller.lookahead == (effective["mpc"]["m"] - 1 + delay if torque_aware else delay)
    if torque_aware:
        # The replay exercises the preview: the torque rows bind in this
        # run, and without the reference ahead (Controller.step before
        # issue 33.7) the torques differ.
        controller.reset()
        held = replay(controller, run, with_preview=False)
        assert np.any(held != want), f"{name}: the preview made no difference"


def test_the_torque_aware_run_differs_without_its_preview_where_the_issue_says():
    """torque_limits.toml's whole run replayed holding the current
    reference (what Controller.step did before ``preview=``): the first
    torque that differs is at t = 0.26 s, and they differ by up to
    111.6 N·m (issue 33.7); with the preview, by nothing."""
    config = EXPERIMENTS / "torque_limits.toml"
    controller = pm.Controller(config)
    run = pm.simulate(config=config)
    want = joint_columns(run.trajectory, "tau", controller.n)
    held = replay(controller, run, with_preview=False)
    differs = np.flatnonzero(np.any(held != want, axis=1))
    assert differs.size and run.trajectory["t"][differs[0]] == pytest.approx(0.26)
    assert np.abs(held - want).max() == pytest.approx(111.6, abs=0.05)
    controller.reset()
    np.testing.assert_array_equal(bits(replay(controller, run)), bits(want))


def test_a_perfect_state_run_needs_its_velocities(short):
    """fr3.toml (PID, perfect-state estimator): Run.velocities are the
    plant's, one per sample and joint, and without them the controller
    refuses the step, naming qd."""
    config = layered("fr3.toml", short)
    run = pm.simulate(config=config)
    v = run.velocities
    assert list(v) == ["t"] + [f"qd{j}" for j in range(1, 8)]
    np.testing.assert_array_equal(v["t"], run.trajectory["t"])
    assert all(len(v[c]) == run.samples and np.all(np.isfinite(v[c])) for c in v)
    # The arm moves: the velocities are not a column of zeros.
    assert np.abs(v["qd1"]).max() > 0.01
    controller = pm.Controller(config)
    q = joint_columns(run.trajectory, "q", 7)
    ref = run.reference
    with pytest.raises(ValueError, match="qd"):
        controller.step(q[0], *(joint_columns(ref, s, 7)[0] for s in ("q", "qd", "qdd")))


def test_a_bad_preview_names_the_argument():
    controller = pm.Controller(EXPERIMENTS / "torque_limits.toml")
    assert controller.lookahead == 5
    q = np.array([0.0, 0.8, -3.1, 0.0, 0.8, 0.0])
    z = np.zeros(6)
    good = np.tile(np.concatenate([q, z, z]), (5, 1))
    nan = good.copy()
    nan[2, 7] = np.nan
    for bad, words in [
        (good[:, :6], "shape (k, 18)"),
        (good[0], "shape (k, 18)"),
        (good[None], "shape (k, 18)"),
        (nan, "element [2, 7] is NaN"),
        (np.full((5, 18), np.inf), "is inf"),
        (good.astype(complex), "real numbers"),
        ("ahead", "preview"),
    ]:
        with pytest.raises(ValueError) as e:
            controller.step(q, q, z, z, preview=bad)
        assert str(e.value).startswith("preview: ") and words in str(e.value), str(e.value)
    # An empty preview, a short one (the end of a run: its last row is
    # held), and rows beyond the lookahead (ignored) are all accepted.
    controller.step(q, q, z, z, preview=good[:0])
    controller.reset()
    short = controller.step(q, q, z, z, preview=good[:2])
    controller.reset()
    padded = controller.step(q, q, z, z, preview=np.vstack([good[:2], np.repeat(good[1:2], 3, axis=0)]))
    controller.reset()
    longer = controller.step(q, q, z, z, preview=np.vstack([good, good]))
    controller.reset()
    exact = controller.step(q, q, z, z, preview=good)
    np.testing.assert_array_equal(bits(short), bits(padded))
    np.testing.assert_array_equal(bits(longer), bits(exact))
    # Outer loops without torque rows read no preview but check it.
    pd = pm.Controller({"controller": {"outer": "pd"}})
    assert pd.lookahead == 0
    with pytest.raises(ValueError, match="^preview: "):
        pd.step(q, q, z, z, preview=nan)
