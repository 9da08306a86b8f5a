"""Every array the bindings read, whatever its dtype, byte order, shape,
strides, alignment or writeability: it is read exactly as NumPy converts it
to float64, or refused with a one-line ValueError naming the argument. Never
a Rust panic (pyo3's PanicException, a BaseException that ``except
Exception`` does not catch), never values read from the wrong place
(issue 29: an unaligned float64 array was replaced by an empty slice and the
slicing after it panicked)."""

from __future__ import annotations

import numpy as np
import pytest

import puma_mpc as pm
from conftest import bits

Q = np.array([0.1, 0.8, -1.1, 0.2, 0.5, 0.3])
Z = np.zeros(6)
QD = np.array([0.3, -0.2, 0.1, 0.4, -0.5, 0.6])


def unaligned(a: np.ndarray) -> np.ndarray:
    """The values of ``a`` (its dtype) in a buffer one byte off alignment."""
    a = np.ascontiguousarray(a)
    buf = bytearray(a.nbytes + 1)
    buf[1:] = a.tobytes()
    out = np.frombuffer(buf, dtype=a.dtype, count=a.size, offset=1).reshape(a.shape)
    if a.dtype.alignment > 1 and a.size > 0:
        assert not out.flags.aligned
    return out


def strided(a: np.ndarray) -> np.ndarray:
    """The values of ``a`` as every other element of a larger array (a
    view: not contiguous)."""
    big = np.zeros((2 * a.size,), dtype=a.dtype)
    big[::2] = a.ravel()
    out = big[::2].reshape(a.shape)
    assert out.size <= 1 or not out.flags.c_contiguous
    return out


def read_only(a: np.ndarray) -> np.ndarray:
    out = np.array(a)
    out.flags.writeable = False
    return out


def value_error_naming(name: str, call, *args, **kwargs) -> None:
    with pytest.raises(ValueError) as e:
        call(*args, **kwargs)
    message = str(e.value)
    assert message.startswith(name + ":") and "\n" not in message, (name, message)


# ---- the cases the issue names ----------------------------------------------

LAYOUTS = {
    "unaligned": unaligned,
    "byte-swapped": lambda a: a.astype(">f8"),
    "strided": strided,
    "read-only": read_only,
    "reversed": lambda a: np.ascontiguousarray(a[::-1])[::-1],
    "float32": lambda a: a.astype(np.float32),
    "unaligned byte-swapped": lambda a: unaligned(a.astype(">f8")),
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_awkward_layouts_are_read_as_their_float64_values(layout):
    make = LAYOUTS[layout]
    robot, controller = pm.Robot(), pm.Controller()
    q = make(Q)
    want = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
    np.testing.assert_array_equal(bits(robot.rne(q, make(QD), make(Z))),
                                  bits(robot.rne(want(q), want(make(QD)), Z)))
    np.testing.assert_array_equal(bits(robot.gravity(q)), bits(robot.gravity(want(q))))
    np.testing.assert_array_equal(bits(robot.inertia(make(np.tile(Q, (3, 1))))),
                                  bits(robot.inertia(want(make(np.tile(Q, (3, 1)))))))
    controller.reset()
    got = controller.step(q, q, make(Z), make(Z))
    controller.reset()
    np.testing.assert_array_equal(bits(got), bits(controller.step(want(q), want(q), Z, Z)))
    P, A = make(np.array([[2.0, 0.5], [0.5, 1.0]])), make(np.ones((1, 2)))
    x, info = pm.QpSolver(P, A).solve(make(np.array([-1.0, -1.0])), make(np.array([0.5])))
    x2, _ = pm.QpSolver(want(P), want(A)).solve(np.array([-1.0, -1.0]), np.array([0.5]))
    assert info.status == "optimal"
    np.testing.assert_array_equal(bits(x), bits(x2))
    np.testing.assert_array_equal(bits(pm.solve_qp(P, make(np.array([-1.0, -1.0])))),
                                  bits(pm.solve_qp(want(P), np.array([-1.0, -1.0]))))


def test_the_issue_29_array_no_longer_panics():
    # C-contiguous, float64, unaligned: rust-numpy's as_slice refuses it.
    buf = np.zeros(7).tobytes()
    a = np.frombuffer(buf, "f8", count=6, offset=1)
    assert a.flags.c_contiguous and not a.flags.aligned
    robot = pm.Robot()
    np.testing.assert_array_equal(bits(robot.gravity(a)), bits(robot.gravity(np.zeros(6))))
    np.testing.assert_array_equal(bits(pm.Controller().step(a, a, a, a)),
                                  bits(pm.Controller().step(Z, Z, Z, Z)))


BAD = {
    "0-d": lambda a: np.array(0.5),
    "object": lambda a: a.astype(object),
    "complex": lambda a: a.astype(complex),
    "bool": lambda a: a.astype(bool),
    "strings": lambda a: a.astype("U8"),
    "datetime": lambda a: np.zeros(a.shape, dtype="M8[s]"),
    "structured": lambda a: np.zeros(a.shape, dtype=[("x", "f8")]),
}


@pytest.mark.parametrize("what", sorted(BAD))
def test_unreadable_arrays_raise_value_error_naming_the_argument(what):
    make = BAD[what]
    robot, controller = pm.Robot(), pm.Controller()
    value_error_naming("q", robot.gravity, make(Q))
    value_error_naming("qdd", robot.rne, Q, Z, make(Z))
    value_error_naming("tau", robot.forward_dynamics, Q, Z, make(Z))
    value_error_naming("qref", controller.step, Q, make(Q), Z, Z)
    value_error_naming("qd", controller.step, Q, Q, Z, Z, qd=make(Z))
    value_error_naming("P", pm.QpSolver, make(np.eye(2)), np.ones((1, 2)))
    value_error_naming("b", pm.QpSolver(np.eye(2), np.ones((1, 2))).solve, np.zeros(2),
                       make(np.zeros(1)))
    value_error_naming("lb", pm.solve_qp, np.eye(2), np.zeros(2), lb=make(np.zeros(2)))


def test_qp_replay_refuses_a_non_square_hessian():
    # Issue 29: P of shape (3, 2) was read as 3×3 from its 6 values.
    from puma_mpc import _puma_mpc

    for P in (np.ones((3, 2)), np.ones((2, 3)), np.ones(4), np.zeros((0, 0))):
        # A, q fitted to P's row count: the (3, 2) P then reached the 3×3
        # read of its 6 values (a panic), the (2, 3) one was read as 2×2.
        n = P.shape[0] if P.ndim == 2 and P.shape[0] else 2
        value_error_naming("P", _puma_mpc._rust_qp_replay, P, np.ones((1, n)), None,
                           np.zeros((1, n)), np.zeros((1, 1)), 1)
    best, status = _puma_mpc._rust_qp_replay(np.eye(2), np.ones((1, 2)), None,
                                             np.zeros((3, 2)), np.ones((3, 1)), 2)
    assert status == ["optimal"] * 3 and len(best) == 3


# ---- the property test: 1 200 random arrays ------------------------------------

DTYPES = ["<f8", ">f8", "<f4", ">f4", "f2", "i1", ">i2", "<i4", ">i8", "u1", "<u4", "u8",
          "?", "c16", "O", "U4", "S4", "M8[ms]", "m8[ms]", "V8"]


def random_array(rng, base: np.ndarray):
    """``base`` changed at random: dtype, byte order, shape (often kept),
    strides, alignment, writeability, dimensions."""
    dtype = np.dtype(DTYPES[rng.integers(len(DTYPES))])
    a = np.asarray(base, dtype=np.float64)
    roll = rng.random()
    if roll < 0.15:
        # Another shape: the first few values of some shape with 0-3 dims.
        shape = tuple(int(s) for s in rng.integers(0, 8, size=rng.integers(0, 4)))
        a = np.resize(a.ravel() if a.size else np.zeros(1), shape)
    elif roll < 0.25 and a.ndim >= 1:
        a = a[np.newaxis]
    try:
        a = a.astype(dtype)
    except (TypeError, ValueError):
        a = np.zeros(a.shape, dtype=dtype)
    layout = rng.integers(5)
    if layout == 1 and a.ndim >= 1:
        a = strided(a)
    elif layout == 2 and a.ndim >= 1:
        a = np.ascontiguousarray(a[::-1])[::-1]
    elif layout == 3 and a.ndim == 2:
        a = np.asfortranarray(a)
    elif layout == 4 and a.dtype != object and a.dtype.kind != "V":
        a = unaligned(a)
    if rng.random() < 0.3:
        a = a.view()
        a.flags.writeable = False
    return a


def as_float64(a):
    """What the bindings promise to read: NumPy's float64 conversion, or None
    where there is none (complex, bool, text, objects, times)."""
    if a.dtype.kind not in "iuf":
        return None
    return np.asarray(a, dtype=np.float64)


def test_random_arrays_never_panic_and_are_read_exactly():
    rng = np.random.default_rng(29)
    robot, controller = pm.Robot(), pm.Controller()
    P, A = np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([[1.0, 1.0], [1.0, -1.0]])
    solver = pm.QpSolver(P, A)
    # (argument name, its valid value, the call with that argument replaced)
    slots = [
        ("q", Q, lambda x: robot.rne(x, QD, Z)),
        ("qd", QD, lambda x: robot.rne(Q, x, Z)),
        ("qdd", Z, lambda x: robot.rne(Q, QD, x)),
        ("q", np.tile(Q, (3, 1)), lambda x: robot.inertia(x)),
        ("q", Q, lambda x: robot.gravity(x)),
        ("q", Q, lambda x: robot.fkine(x)),
        ("tau", Z, lambda x: robot.forward_dynamics(Q, QD, x)),
        ("q", Q, lambda x: (controller.reset(), controller.step(x, Q, Z, Z))[1]),
        ("qddref", Z, lambda x: (controller.reset(), controller.step(Q, Q, Z, x))[1]),
        ("P", P, lambda x: pm.QpSolver(x, A).solve(np.zeros(2), np.ones(2))[0]),
        ("A", A, lambda x: pm.QpSolver(P, x).solve(np.zeros(2), np.ones(2))[0]),
        ("q", np.array([-1.0, -1.0]), lambda x: solver.solve(x, np.ones(2), warm_start=False)[0]),
        ("b", np.array([0.5, 0.25]), lambda x: solver.solve(np.zeros(2), x, warm_start=False)[0]),
        ("P", P, lambda x: pm.solve_qp(x, np.array([-1.0, 0.0]))),
        ("G", A, lambda x: pm.solve_qp(P, np.array([-1.0, 0.0]), G=x, h=np.ones(2))),
        ("ub", np.array([0.2, 0.3]), lambda x: pm.solve_qp(P, np.array([-1.0, -1.0]), ub=x)),
    ]
    cases = 1200
    worked = refused = 0
    for k in range(cases):
        name, base, call = slots[k % len(slots)]
        x = random_array(rng, base)
        plain = as_float64(x)
        try:
            got = call(x)
        except ValueError as e:
            message = str(e)
            assert "\n" not in message, (k, message)
            if not message.startswith(name + ":"):
                # Refused for its values (say, a P that is not positive
                # definite), not its layout: so is NumPy's float64 copy.
                assert plain is not None, (k, x.dtype, message)
                with pytest.raises(ValueError) as again:
                    call(np.ascontiguousarray(plain))
                assert str(again.value) == message, k
            refused += 1
            continue
        except Exception as e:  # noqa: BLE001 (a PanicException is not one)
            # An ordinary error of the values (not of reading them): the
            # float64 copy gives the same.
            assert plain is not None, (k, x.dtype, repr(e))
            with pytest.raises(type(e)) as again:
                call(np.ascontiguousarray(plain))
            assert str(again.value) == str(e), k
            refused += 1
            continue
        # Worked: on exactly the values NumPy's float64 conversion gives.
        assert plain is not None, (k, x.dtype, "accepted an array it cannot read")
        want = call(np.ascontiguousarray(plain))
        if got is None or want is None:
            assert got is None and want is None, k
        else:
            np.testing.assert_array_equal(bits(got), bits(want), err_msg=f"case {k}")
        worked += 1
    # Both outcomes were exercised, many times each.
    assert worked > 200 and refused > 200, (worked, refused)
