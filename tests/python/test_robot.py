"""puma_mpc.Robot against the PUMA 560 reference values of
tests/fixtures/dynamics (Robotics Toolbox 1.5.0, cross-checked with
Pinocchio 4.1.0; provenance in its README) and against the CLI's
``dynamics`` subcommand.

Tolerance 1e-9, as the issue asks and as tests/robot/dynamics_reference.rs
uses: the references have 17 significant digits and agree with Pinocchio
to 1e-13, so anything beyond round-off is a modelling error. Torques and
inertias are compared with |x − ref| ≤ 1e-9·max(1, |ref|) (they range over
1e-15..1e2: absolute for the small entries, where only the round-off of
the large terms they cancel remains, relative for the large ones); poses
and integrated states at 1e-9 absolute.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

import puma_mpc as pm
from conftest import FIXTURES, bits

DYN = FIXTURES / "dynamics"
QN = np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0])
TOL = 1e-9


def table(name: str) -> dict[str, np.ndarray]:
    with open(DYN / name) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(DYN / name, delimiter=",", skiprows=1, ndmin=2)
    assert data.shape[0] >= 10, name
    return {n: data[:, i] for i, n in enumerate(names)}


def block(t: dict, stem: str, n: int = 6) -> np.ndarray:
    return np.column_stack([t[f"{stem}{j}"] for j in range(1, n + 1)])


def matrix_block(t: dict, stem: str, rows: int, cols: int) -> np.ndarray:
    return np.stack(
        [np.column_stack([t[f"{stem}{i}{j}"] for j in range(1, cols + 1)]) for i in range(1, rows + 1)],
        axis=1,
    )


def assert_close(got, want, relative=True):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape
    scale = np.maximum(1.0, np.abs(want)) if relative else 1.0
    err = np.abs(got - want) / scale
    assert err.max() <= TOL, f"worst {err.max():.3e} at {np.unravel_index(err.argmax(), err.shape)}"


RNE_CASES = {
    "rne_reference.csv": {},
    "rne_nocoulomb.csv": {"friction": "viscous"},
    "rne_nofriction.csv": {"friction": "none"},
    "rne_nogravity_nofriction.csv": {"friction": "none", "gravity": False},
    "rne_rigidbody.csv": {"friction": "none", "armature": False},
}


@pytest.fixture(scope="module")
def puma():
    return pm.Robot()


@pytest.mark.parametrize("name", sorted(RNE_CASES))
def test_rne_equals_the_reference(puma, name):
    t = table(name)
    q, qd, qdd, tau = (block(t, s) for s in ("q", "qd", "qdd", "tau"))
    got = puma.rne(q, qd, qdd, **RNE_CASES[name])
    assert got.shape == (len(q), 6)
    assert_close(got, tau)
    # One row at a time: the same numbers, shape (6,).
    for r in range(len(q)):
        row = puma.rne(q[r], qd[r], qdd[r], **RNE_CASES[name])
        assert row.shape == (6,)
        np.testing.assert_array_equal(bits(row), bits(got[r]))


@pytest.mark.parametrize("name,armature", [("inertia_reference.csv", True), ("inertia_noarmature.csv", False)])
def test_inertia_equals_the_reference(puma, name, armature):
    t = table(name)
    q = block(t, "q")
    got = puma.inertia(q, armature=armature)
    assert got.shape == (len(q), 6, 6)
    assert_close(got, matrix_block(t, "M", 6, 6))
    assert puma.inertia(q[0], armature=armature).shape == (6, 6)


def test_gravity_equals_the_reference(puma):
    t = table("gravity_reference.csv")
    got = puma.gravity(block(t, "q"))
    assert_close(got, block(t, "g"))
    # g(q) is the torque that holds the arm still.
    q = block(t, "q")
    zero = np.zeros_like(q)
    assert_close(puma.rne(q, zero, zero, friction="none"), got)


def test_fkine_equals_the_reference(puma):
    t = table("fkine_reference.csv")
    got = puma.fkine(block(t, "q"))
    assert got.shape == (len(t["q1"]), 4, 4)
    assert_close(got, matrix_block(t, "T", 4, 4), relative=False)


@pytest.mark.parametrize("name,friction", [("fdyn_reference.csv", "none"), ("fdyn_viscous.csv", "viscous")])
def test_forward_dynamics_integrates_to_the_reference(puma, name, friction):
    # The reference's set-up (REFERENCE_README.md): qn at rest, constant τ
    # (in every row), classical RK4 on [q, q̇] with dt = 1e-4 s, rows every
    # 10 ms.
    t = table(name)
    q, qd, tau = block(t, "q"), block(t, "qd"), block(t, "tau")
    np.testing.assert_array_equal(q[0], QN)
    tau0 = tau[0]
    f = lambda x, v: puma.forward_dynamics(x, v, tau0, friction=friction)  # noqa: E731
    dt = 1e-4
    x, v = QN.copy(), np.zeros(6)
    for r in range(1, len(q)):
        for _ in range(100):
            k1x, k1v = v, f(x, v)
            k2x, k2v = v + 0.5 * dt * k1v, f(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
            k3x, k3v = v + 0.5 * dt * k2v, f(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
            k4x, k4v = v + dt * k3v, f(x + dt * k3x, v + dt * k3v)
            x = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        assert_close(x, q[r], relative=False)
        assert_close(v, qd[r], relative=False)


def test_forward_dynamics_inverts_rne(puma):
    rng = np.random.default_rng(5)
    q = rng.uniform(-2, 2, (50, 6))
    qd = rng.uniform(-1, 1, (50, 6))
    qdd = rng.uniform(-3, 3, (50, 6))
    for opts in ({}, {"friction": "viscous"}, {"friction": "none", "armature": False, "gravity": False}):
        tau = puma.rne(q, qd, qdd, **opts)
        assert_close(puma.forward_dynamics(q, qd, tau, **opts), qdd)


def test_one_row_is_used_for_every_row_of_the_others(puma):
    t = table("rne_reference.csv")
    q, qd, qdd = (block(t, s) for s in ("q", "qd", "qdd"))
    got = puma.rne(q[3], qd, qdd)
    want = puma.rne(np.tile(q[3], (len(qd), 1)), qd, qdd)
    np.testing.assert_array_equal(bits(got), bits(want))


def test_any_real_dtype_and_layout_reads_the_same_values(puma):
    t = table("gravity_reference.csv")
    q = block(t, "q")
    want = puma.gravity(q)
    fortran = np.asfortranarray(q)
    strided = np.repeat(q, 2, axis=0)[::2]
    assert not fortran.flags.c_contiguous and not strided.flags.c_contiguous
    for other in (fortran, strided, q.tolist()):
        np.testing.assert_array_equal(bits(puma.gravity(other)), bits(want))
    ints = np.array([[0, 1, -1, 0, 1, 0]], dtype=np.int32)
    np.testing.assert_array_equal(bits(puma.gravity(ints)), bits(puma.gravity(ints.astype(float))))
    assert puma.gravity(np.zeros((0, 6))).shape == (0, 6)


# The CLI's `dynamics` on the same fixture: the same numbers, bit for bit.
CLI_CASES = [
    ("torque", "rne_reference.csv", []),
    ("torque", "rne_reference.csv", ["--friction", "viscous", "--armature", "off", "--gravity", "off"]),
    ("inertia", "inertia_reference.csv", ["--armature", "off"]),
    ("gravity", "gravity_reference.csv", []),
    ("pose", "fkine_reference.csv", []),
]


@pytest.mark.parametrize("quantity,name,flags", CLI_CASES)
def test_robot_equals_the_dynamics_subcommand(cli, puma, quantity, name, flags):
    done = cli("dynamics", "--input", DYN / name, "--quantity", quantity, *flags)
    lines = done.stdout.splitlines()
    header = lines[0].split(",")
    out = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)
    t = table(name)
    q = block(t, "q")
    opts = dict(zip(flags[0::2], flags[1::2]))
    if quantity == "torque":
        got = puma.rne(
            q,
            block(t, "qd"),
            block(t, "qdd"),
            friction=opts.get("--friction", "full"),
            armature=opts.get("--armature", "on"),
            gravity=opts.get("--gravity", "on"),
        )
        stem, width = "tau", 6
    elif quantity == "inertia":
        got = puma.inertia(q, armature=opts.get("--armature", "on") == "on").reshape(len(q), 36)
        stem, width = "M", 36
    elif quantity == "gravity":
        got, stem, width = puma.gravity(q), "g", 6
    else:
        got, stem, width = puma.fkine(q).reshape(len(q), 16), "T", 16
    first = next(i for i, h in enumerate(header) if h in (f"{stem}1", f"{stem}11"))
    np.testing.assert_array_equal(bits(got), bits(out[:, first : first + width]))


def test_robot_properties(puma):
    assert puma.n == 6 and puma.name == "puma560"
    assert puma.limits.shape == (6, 2)
    assert np.all(puma.limits[:, 0] < puma.limits[:, 1])
    assert "puma560" in repr(puma)


@pytest.mark.parametrize("arm,n", [("ur5", 6), ("panda", 7)])
def test_a_urdf_arm_equals_its_pinocchio_reference(arm, n):
    # tests/fixtures/urdf (Pinocchio 4.1.0, rigid body and gravity only:
    # no armature, no friction); same 1e-9 rule.
    # The Panda to its hand, fingers locked at 0 (the fixture's reduced
    # model).
    robot = pm.Robot(f"data/robots/{arm}.urdf", tip="panda_hand" if arm == "panda" else None)
    assert robot.n == n
    t = {}
    with open(FIXTURES / "urdf" / f"{arm}.csv") as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(FIXTURES / "urdf" / f"{arm}.csv", delimiter=",", skiprows=1)
    t = {name: data[:, i] for i, name in enumerate(names)}
    q, qd, qdd = (block(t, s, n) for s in ("q", "qd", "qdd"))
    rigid = {"friction": "none", "armature": False}
    assert_close(robot.rne(q, qd, qdd, **rigid), block(t, "tau", n))
    assert_close(robot.inertia(q, armature=False), matrix_block(t, "M", n, n))
    assert_close(robot.gravity(q), block(t, "g", n))
    assert_close(robot.fkine(q), matrix_block(t, "T", 4, 4), relative=False)
    assert_close(robot.forward_dynamics(q, qd, block(t, "tau_fd", n), **rigid), block(t, "qdd_fd", n))
    with pytest.raises(ValueError, match=r"expected shape \(7,\)" if n == 7 else r"\(6,\)"):
        robot.gravity(np.zeros(n + 1))
