"""Bad input raises ValueError with the CLI's one-line message, and never
crashes the interpreter.

Where the CLI has the same input (a configuration or reference file, a
URDF, a flag), the message is compared with the CLI's word for word (its
stderr without the ``error: `` prefix). Arrays are checked for shape, dtype
and finiteness, each error one line naming the argument.
"""

from __future__ import annotations

import numpy as np
import pytest

import puma_mpc as pm
from conftest import cli_error

Q = np.array([0.0, 0.8, -3.1, 0.0, 0.8, 0.0])
Z = np.zeros(6)


def one_line_value_error(call, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as e:
        call(*args, **kwargs)
    message = str(e.value)
    assert "\n" not in message and message, message
    return message


# ---- simulate: the CLI's messages ----------------------------------------

BAD_CONFIGS = {
    "unknown-key.toml": "[run]\nh = 0.01\nhh = 0.02\n",
    "bad-type.toml": "[mpc]\np = \"many\"\n",
    "bad-value.toml": "[mpc]\nm = 0\n",
    "bad-horizon.toml": "[mpc]\np = 3\nm = 6\n",
    "not-toml.toml": "[run\n",
    "unknown-solver.toml": "[controller]\nsolver = \"qpoases\"\n",
}


@pytest.mark.parametrize("name", sorted(BAD_CONFIGS))
def test_a_bad_config_file_gives_the_cli_message(cli, tmp_path, name):
    path = tmp_path / name
    path.write_text(BAD_CONFIGS[name])
    want = cli_error(cli("simulate", "--config", path, "--out", tmp_path / "o", check=False))
    assert one_line_value_error(pm.simulate, config=path) == want
    # The controller reads a configuration the same way.
    assert one_line_value_error(pm.Controller, path) == want
    assert not (tmp_path / "o").exists()


def test_a_missing_config_file_gives_the_cli_message(cli, tmp_path):
    path = tmp_path / "missing.toml"
    want = cli_error(cli("simulate", "--config", path, check=False))
    assert one_line_value_error(pm.simulate, config=path) == want
    assert one_line_value_error(pm.Controller, str(path)) == want


BAD_REFS = {
    "nan.csv": "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.1,0,0,0,0,nan\n",
    "outside.csv": "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,0,0,99\n",
    "missing-column.csv": "t,q1,q2,q3,q4,q5\n0,0,0,0,0,0\n1,0,0,0,0,0\n",
    "one-row.csv": "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n",
    "times.csv": "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n",
    "text.csv": "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0,zero,0,0,0,0\n",
}


@pytest.mark.parametrize("name", sorted(BAD_REFS))
def test_a_bad_reference_file_gives_the_cli_message(cli, tmp_path, name):
    path = tmp_path / name
    path.write_text(BAD_REFS[name])
    want = cli_error(cli("simulate", "--ref", path, "--out", tmp_path / "o", check=False))
    assert one_line_value_error(pm.simulate, ref=path) == want
    want = cli_error(
        cli("simulate", "--config", "experiments/paper.toml", "--ref", path, check=False)
    )
    assert one_line_value_error(pm.simulate, config="experiments/paper.toml", ref=str(path)) == want


def test_a_missing_reference_file_gives_the_cli_message(cli, tmp_path):
    path = tmp_path / "missing.csv"
    want = cli_error(cli("simulate", "--ref", path, check=False))
    assert one_line_value_error(pm.simulate, ref=path) == want


def test_a_dict_config_is_told_by_its_keys(cli, tmp_path):
    message = one_line_value_error(pm.simulate, config={"run": {"hh": 1}})
    assert message.startswith("config dict: `run.hh`: unknown field `hh`"), message
    message = one_line_value_error(pm.simulate, config={"mpc": {"p": "many"}})
    assert message.startswith("config dict: `mpc.p`: invalid type"), message
    message = one_line_value_error(pm.simulate, config={"mcp": {"p": 3}})
    assert message.startswith("config dict: `mcp`: unknown field `mcp`"), message
    # A value out of range: the CLI's message, the dict in place of the file.
    path = tmp_path / "m.toml"
    path.write_text(BAD_CONFIGS["bad-value.toml"])
    want = cli_error(cli("simulate", "--config", path, check=False))
    got = one_line_value_error(pm.simulate, config={"mpc": {"m": 0}})
    assert got == want.replace(str(path), "config dict")
    one_line_value_error(pm.simulate, config={"run": {"h": float("nan")}})
    one_line_value_error(pm.simulate, config={1: 2})
    one_line_value_error(pm.simulate, config={"run": {"h": object()}})
    one_line_value_error(pm.simulate, config=5)
    one_line_value_error(pm.Controller, {"controller": {"outer": "mpcc"}})


def test_a_bad_reference_array_is_told_by_its_row():
    names = ["t"] + [f"q{j}" for j in range(1, 7)]
    good = np.zeros((2, 7))
    good[1, 0] = 1.0
    outside = good.copy()
    outside[1, 6] = 99.0
    message = one_line_value_error(pm.simulate, ref=(outside, names))
    assert message.startswith("ref array row 1: column `q6`: "), message
    times = good.copy()
    times[1, 0] = 0.0
    assert one_line_value_error(pm.simulate, ref=(times, names)).startswith("ref array row 1: ")
    nan = good.copy()
    nan[1, 3] = np.nan
    assert "ref: element [1, 3] is NaN" in one_line_value_error(pm.simulate, ref=(nan, names))
    assert "shape" in one_line_value_error(pm.simulate, ref=(good, names[:-1]))
    assert "shape" in one_line_value_error(pm.simulate, ref=(good[0], names))
    assert "missing" in one_line_value_error(pm.simulate, ref=(good[:, :6], names[:6]))
    one_line_value_error(pm.simulate, ref=(good.astype(complex), names))
    one_line_value_error(pm.simulate, ref=(good, ["t", "q1", "q2", "q3", "q4", "q5", "q,6"]))
    one_line_value_error(pm.simulate, ref=(good, "t,q1"))
    one_line_value_error(pm.simulate, ref={"t": [0.0, 1.0], "q1": [0.0]})
    one_line_value_error(pm.simulate, ref={"t": [[0.0, 1.0]]})
    one_line_value_error(pm.simulate, ref=5)
    one_line_value_error(pm.simulate, ref=(good,))


def test_a_run_that_would_not_fit_in_memory_is_refused():
    # 5·10⁸ samples: below the configuration's limit (10⁹), far above any
    # machine's memory at ~1.1 kB a sample.
    message = one_line_value_error(pm.simulate, config={"run": {"duration": 5e6}})
    assert "in memory" in message and "streams a run to disk" in message, message


# ---- Robot -----------------------------------------------------------------


def test_robot_loading_gives_the_cli_message(cli, tmp_path):
    args = ("dynamics", "--input", "tests/fixtures/dynamics/gravity_reference.csv", "--quantity", "gravity")
    missing = tmp_path / "missing.urdf"
    want = cli_error(cli(*args, "--robot", missing, check=False))
    assert one_line_value_error(pm.Robot, str(missing)) == want
    assert one_line_value_error(pm.Robot, missing) == want
    want = cli_error(cli(*args, "--tip", "link6", check=False))
    assert one_line_value_error(pm.Robot, "puma560", tip="link6") == want
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/></robot>")
    want = cli_error(cli(*args, "--robot", bad, check=False))
    assert one_line_value_error(pm.Robot, str(bad)) == want
    one_line_value_error(pm.Robot, 5)


BAD_JOINT_ARRAYS = {
    "too short": np.zeros(5),
    "too long": np.zeros(7),
    "wrong columns": np.zeros((3, 5)),
    "3-D": np.zeros((2, 3, 6)),
    "scalar": 0.5,
    "nan": np.array([0, 0, np.nan, 0, 0, 0.0]),
    "inf": np.array([[0, 0, 0, 0, 0, 0.0], [0, 0, 0, 0, 0, np.inf]]),
    "complex": np.zeros(6, dtype=complex),
    "bool": np.zeros(6, dtype=bool),
    "strings": np.array(["0"] * 6),
    "objects": np.array([None] * 6, dtype=object),
    "ragged": [[0.0] * 6, [0.0] * 5],
    "none": None,
    "dict": {"q1": 0.0},
}


@pytest.mark.parametrize("what", sorted(BAD_JOINT_ARRAYS))
def test_robot_checks_shape_dtype_and_finiteness(what):
    robot = pm.Robot()
    bad = BAD_JOINT_ARRAYS[what]
    for message in (
        one_line_value_error(robot.rne, bad, Z, Z),
        one_line_value_error(robot.inertia, bad),
        one_line_value_error(robot.gravity, bad),
        one_line_value_error(robot.fkine, bad),
        one_line_value_error(robot.forward_dynamics, Q, Z, bad),
    ):
        assert message.startswith(("q:", "tau:")), message
    assert one_line_value_error(robot.rne, Q, bad, Z).startswith("qd:")
    assert one_line_value_error(robot.rne, Q, Z, bad).startswith("qdd:")


def test_robot_options_and_row_counts_are_checked():
    robot = pm.Robot()
    one_line_value_error(robot.rne, np.zeros((3, 6)), np.zeros((4, 6)), Z)
    assert "friction" in one_line_value_error(robot.rne, Q, Z, Z, friction="coulomb")
    assert "armature" in one_line_value_error(robot.rne, Q, Z, Z, armature="maybe")
    assert "gravity" in one_line_value_error(robot.rne, Q, Z, Z, gravity=1)
    assert "armature" in one_line_value_error(robot.inertia, Q, armature="yes")
    one_line_value_error(robot.forward_dynamics, Q, Z, Z, friction=3)
    # The CLI's spellings work.
    np.testing.assert_array_equal(robot.rne(Q, Z, Z, armature="off"), robot.rne(Q, Z, Z, armature=False))


# ---- Controller --------------------------------------------------------------


@pytest.mark.parametrize("what", sorted(BAD_JOINT_ARRAYS))
def test_controller_step_checks_its_arrays(what):
    controller = pm.Controller()
    bad = BAD_JOINT_ARRAYS[what]
    for i, name in enumerate(("q", "qref", "qdref", "qddref")):
        args = [Q, Q, Z, Z]
        args[i] = bad
        assert one_line_value_error(controller.step, *args).startswith(name + ":")
    # A 2-D array is no single sample.
    one_line_value_error(controller.step, np.zeros((1, 6)), Q, Z, Z)
    # The controller still works after refusing.
    assert np.all(np.isfinite(controller.step(Q, Q, Z, Z)))


# ---- QpSolver and solve_qp ----------------------------------------------------


def test_qp_solver_checks_its_data():
    P, A = np.eye(2), np.ones((1, 2))
    cases = {
        "P": [np.eye(2)[:, :1], np.zeros(2), np.array([[1.0, 2.0], [0.0, 1.0]]), -np.eye(2),
              np.array([[1.0, np.nan], [np.nan, 1.0]]), np.zeros((0, 0)), np.eye(2, dtype=complex)],
        "A": [np.ones((1, 3)), np.ones(2), np.array([[np.inf, 0.0]])],
    }
    for bad in cases["P"]:
        one_line_value_error(pm.QpSolver, bad, A)
        one_line_value_error(pm.solve_qp, bad, np.zeros(2))
    for bad in cases["A"]:
        one_line_value_error(pm.QpSolver, P, bad)
    assert "positive definite" in one_line_value_error(pm.QpSolver, -np.eye(2), A)
    assert "symmetric" in one_line_value_error(pm.QpSolver, np.array([[1.0, 0.5], [0.0, 1.0]]), A)
    for groups in ([[0, 0]], [[1]], [[0], [1]], [[-1]], "ab", [[0.5]], [[True]], 3):
        one_line_value_error(pm.QpSolver, P, A, groups=groups)
    for settings in ({"primal_tol": -1.0}, {"dependency_tol": 2.0}, {"max_iterations": 0},
                     {"max_iterations": -3}, {"refresh_interval": 0}):
        one_line_value_error(pm.QpSolver, P, A, **settings)


def test_qp_solve_checks_its_arrays():
    solver = pm.QpSolver(np.eye(2), np.ones((1, 2)))
    for q, b in [
        (np.zeros(3), np.zeros(1)),
        (np.zeros(2), np.zeros(2)),
        (np.array([np.nan, 0.0]), np.zeros(1)),
        (np.array([np.inf, 0.0]), np.zeros(1)),
        (np.zeros(2), np.array([np.nan])),
        (np.zeros(2), np.array([-np.inf])),
        (np.zeros(2, dtype=complex), np.zeros(1)),
        ("ab", np.zeros(1)),
    ]:
        one_line_value_error(solver.solve, q, b)
    x, info = solver.solve(np.zeros(2), np.array([np.inf]))
    assert info.status == "optimal"


def test_solve_qp_checks_its_arguments():
    P, q = np.eye(2), np.zeros(2)
    assert "both" in one_line_value_error(pm.solve_qp, P, q, G=np.ones((1, 2)))
    assert "both" in one_line_value_error(pm.solve_qp, P, q, h=np.ones(1))
    assert "both" in one_line_value_error(pm.solve_qp, P, q, A=np.ones((1, 2)))
    one_line_value_error(pm.solve_qp, P, q, G=np.ones((1, 2)), h=np.ones(2))
    one_line_value_error(pm.solve_qp, P, q, G=np.ones((1, 3)), h=np.ones(1))
    one_line_value_error(pm.solve_qp, P, q, A=np.ones((1, 2)), b=np.array([np.inf]))
    one_line_value_error(pm.solve_qp, P, q, lb=np.array([np.nan, 0.0]))
    # lb = +inf and ub = −inf are bounds no point meets: None, not an
    # error (test_qp.py); NaN is an error.
    one_line_value_error(pm.solve_qp, P, q, ub=np.array([np.nan, 0.0]))
    one_line_value_error(pm.solve_qp, P, q, G=np.ones((1, 2)), h=np.array([np.nan]))
    one_line_value_error(pm.solve_qp, P, q, ub=np.zeros(3))
    one_line_value_error(pm.solve_qp, P, np.zeros(3))


# ---- nothing crashes -----------------------------------------------------------

GARBAGE = [None, 0, -1, 1e308, float("nan"), "", "x", b"\x00", [], [[]], {}, (1, 2), object(),
           np.zeros(0), np.zeros((0, 6)), np.zeros((2, 0)), np.full(6, np.nan),
           np.zeros(6, dtype=np.float32)[::2], np.array(["a"]), np.zeros((1, 1, 1, 1))]


def test_garbage_anywhere_raises_an_exception_not_a_crash():
    """Every argument of every entry point fed garbage: only ordinary
    exceptions (a Rust panic would surface as pyo3's PanicException, a
    BaseException that pytest.raises(Exception) does not catch)."""
    robot, controller = pm.Robot(), pm.Controller()
    solver = pm.QpSolver(np.eye(2), np.ones((1, 2)))
    calls = [
        lambda g: pm.simulate(config=g),
        lambda g: pm.simulate(ref=g),
        lambda g: pm.Robot(g),
        lambda g: pm.Robot("puma560", tip=g),
        lambda g: robot.rne(g, Z, Z),
        lambda g: robot.rne(Q, Z, Z, friction=g),
        lambda g: robot.inertia(g),
        lambda g: robot.inertia(Q, armature=g),
        lambda g: robot.gravity(g),
        lambda g: robot.forward_dynamics(Q, g, Z),
        lambda g: robot.fkine(g),
        lambda g: pm.Controller(g),
        lambda g: controller.step(g, Q, Z, Z),
        lambda g: controller.step(Q, Q, Z, Z, qd=g),
        lambda g: pm.QpSolver(g, np.ones((1, 2))),
        lambda g: pm.QpSolver(np.eye(2), g),
        lambda g: pm.QpSolver(np.eye(2), np.ones((1, 2)), groups=g),
        lambda g: solver.solve(g, np.zeros(1)),
        lambda g: solver.solve(np.zeros(2), g),
        lambda g: pm.solve_qp(g, np.zeros(2)),
        lambda g: pm.solve_qp(np.eye(2), np.zeros(2), G=g, h=g),
        lambda g: pm.solve_qp(np.eye(2), np.zeros(2), lb=g),
    ]
    for call in calls:
        for g in GARBAGE:
            try:
                call(g)
            except (ValueError, TypeError, OverflowError):
                pass
    # Still usable afterwards.
    assert np.all(np.isfinite(robot.gravity(Q)))
    assert solver.solve(np.zeros(2), np.zeros(1))[1].status == "optimal"
