"""puma_mpc.QpSolver and puma_mpc.solve_qp.

- The reference QPs of tests/fixtures/qp/ (the paper's MPC QPs, solved by
  Clarabel at 1e-10 and cross-checked by DAQP; provenance in its README)
  to 1e-8 in x: the reference's two solvers agree with each other to
  5.0e-9 (step 1, index.json's daqp_diff), which is as far as the
  reference itself is known, so 1e-8 is twice its own uncertainty.
- 200 random strictly convex QPs, feasible and infeasible by
  construction, checked by their KKT conditions to 1e-8 (data of order 1,
  so absolute; the solver's own primal tolerance is 1e-9), infeasible ones
  by their status.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import puma_mpc as pm
from conftest import FIXTURES, bits

QP = FIXTURES / "qp"
STEPS = [1, 15, 28, 60, 100]
KKT_TOL = 1e-8


@pytest.fixture(scope="module")
def common():
    with open(QP / "common_h0.01_p150_m6.json") as f:
        c = json.load(f)
    return np.array(c["P"]), np.array(c["Omega"]), c["m"], c["p"]


def step(k: int) -> dict:
    with open(QP / f"step_{k:04d}.json") as f:
        return json.load(f)


def per_joint_groups(m: int, p: int) -> list[list[int]]:
    """The controller's row groups: per block (u, −u, Δu, −Δu, z, −z), per
    joint (tests/common/mod.rs per_joint_groups)."""
    groups, start = [], 0
    for length in [6 * m] * 4 + [6 * p] * 2:
        for j in range(6):
            groups.append([r for r in range(start, start + length) if (r - start) % 6 == j])
        start += length
    return groups


@pytest.mark.parametrize("grouped", [False, True])
@pytest.mark.parametrize("warm", [False, True])
def test_reference_qps_equal_the_reference_solutions(common, grouped, warm):
    P, Omega, m, p = common
    solver = pm.QpSolver(P, Omega, groups=per_joint_groups(m, p) if grouped else None)
    # Diagonal weights: six independent joints once the rows are grouped.
    assert solver.n_parts == (6 if grouped else 1)
    assert (solver.n_var, solver.n_rows) == (36, 1944)
    for k in STEPS:  # closed-loop order: each warm-started from the last
        s = step(k)
        q, omega = np.array(s["q"]), np.array(s["omega"])
        x, info = solver.solve(q, omega, warm_start=warm)
        sol = s["solution"]
        assert info.status == "optimal", k
        assert np.abs(x - np.array(sol["theta"])).max() < 1e-8, k
        # The reference's rows with a multiplier above 1e-5 of the largest
        # are our active set (the rest are interior-point artefacts with
        # slack 1e-7, tests/qp/qp_active_set.rs).
        lam = np.array(sol["lambda_Omega"])
        strong = [r for r in sol["active_rows"] if lam[r] > 1e-5 * max(1.0, np.abs(lam).max())]
        assert info.active.tolist() == strong, k
        assert info["active"].tolist() == strong
        kkt = kkt_residuals(P, q, Omega, omega, x, info)
        assert max(kkt.values()) < 1e-9 * max(1.0, np.abs(q).max()), (k, kkt)
        assert info.iterations >= len(strong) or warm
        assert info.solve_time > 0


def kkt_residuals(P, q, A, b, x, info) -> dict:
    active, lam = info.active, info.multipliers
    grad = P @ x + q + A[active].T @ lam
    slack = A @ x - b if len(b) else np.zeros(0)
    return {
        "stationarity": float(np.abs(grad).max()),
        "primal": float(max(0.0, slack.max())) if len(b) else 0.0,
        "dual": float(max(0.0, (-lam).max())) if len(lam) else 0.0,
        "complementarity": float(np.abs(lam * slack[active]).max()) if len(lam) else 0.0,
    }


def random_qp(rng, feasible: bool):
    """A strictly convex QP of order-1 data: feasible (b = A x0 + s, s ≥ 0,
    a third of the rows tight at x0), or infeasible by a Farkas
    certificate y > 0 with Aᵀy = 0 and bᵀy = −1/2."""
    n = int(rng.integers(1, 13))
    m = int(rng.integers(0 if feasible else 2, 31))
    M = rng.normal(size=(n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    q = rng.normal(size=n)
    A = rng.normal(size=(m, n))
    if feasible:
        x0 = rng.normal(size=n)
        b = A @ x0 + rng.uniform(0.0, 1.0, m) * (rng.random(m) > 1 / 3)
    else:
        y = rng.uniform(0.5, 2.0, m)
        A[-1] = -(y[:-1] @ A[:-1]) / y[-1]
        b = rng.normal(size=m)
        b[-1] = (-0.5 - b[:-1] @ y[:-1]) / y[-1]
    return P, q, A, b


def test_random_qps_satisfy_kkt_or_are_reported_infeasible():
    rng = np.random.default_rng(16)
    counts = {"optimal": 0, "infeasible": 0}
    for i in range(200):
        feasible = i % 4 != 3  # 150 feasible, 50 infeasible
        P, q, A, b = random_qp(rng, feasible)
        solver = pm.QpSolver(P, A)
        x, info = solver.solve(q, b)
        via_solve_qp = pm.solve_qp(P, q, G=A if len(b) else None, h=b if len(b) else None)
        if feasible:
            assert info.status == "optimal", i
            kkt = kkt_residuals(P, q, A, b, x, info)
            assert max(kkt.values()) <= KKT_TOL, (i, kkt)
            # solve_qp (qpsolvers' convention) gives the same point.
            assert via_solve_qp is not None
            np.testing.assert_array_equal(bits(via_solve_qp), bits(x))
            # Warm from its own solution: the same point again (re-solved
            # on the kept active set by triangular solves instead of the
            # cold path's steps: equal to rounding).
            x2, info2 = solver.solve(q, b)
            assert np.abs(x2 - x).max() <= 1e-9
            assert max(kkt_residuals(P, q, A, b, x2, info2).values()) <= KKT_TOL
            assert info2.iterations <= info.iterations
        else:
            assert info.status == "infeasible", i
            assert via_solve_qp is None
        counts[info.status] += 1
    assert counts == {"optimal": 150, "infeasible": 50}


def test_solve_qp_follows_the_qpsolvers_convention():
    rng = np.random.default_rng(3)
    n = 5
    P = np.diag(rng.uniform(1.0, 3.0, n))
    q = rng.normal(size=n) * 3
    # Box bounds on a diagonal P: the clipped unconstrained minimiser;
    # -inf/+inf entries bound nothing.
    lb = np.array([-0.5, -np.inf, -0.5, -0.5, -0.5])
    ub = np.array([0.5, 0.5, np.inf, 0.5, 0.5])
    x = pm.solve_qp(P, q, lb=lb, ub=ub)
    np.testing.assert_allclose(x, np.clip(-q / np.diag(P), lb, ub), atol=1e-12)
    # An equality: min ½‖x‖² + qᵀx s.t. Σx = 1 has x = −q + (1 + Σq)/n.
    x = pm.solve_qp(np.eye(n), q, A=np.ones(n), b=1.0)
    np.testing.assert_allclose(x, -q + (1 + q.sum()) / n, atol=1e-12)
    # G as one row (1-D) and h as a number; rows with h = +inf bind nothing.
    x = pm.solve_qp(np.eye(2), np.array([-2.0, -2.0]), G=np.array([1.0, 1.0]), h=1.0)
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-12)
    G = np.array([[1.0, 1.0], [1.0, 0.0]])
    x = pm.solve_qp(np.eye(2), np.array([-2.0, -2.0]), G=G, h=np.array([np.inf, 0.25]))
    np.testing.assert_allclose(x, [0.25, 2.0], atol=1e-12)
    # Infeasible: None.
    assert pm.solve_qp(np.eye(1), np.zeros(1), lb=np.ones(1), ub=np.zeros(1)) is None
    assert pm.solve_qp(np.eye(2), np.zeros(2), A=np.eye(2), b=np.ones(2), G=np.ones(2), h=1.0) is None

    # A sparse matrix (anything with toarray(), as scipy.sparse) is read dense.
    class Sparse:
        def __init__(self, a):
            self.a = a

        def toarray(self):
            return self.a

    x = pm.solve_qp(Sparse(np.eye(2)), np.array([-2.0, -2.0]), G=Sparse(np.ones((1, 2))), h=np.ones(1))
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-12)


def test_groups_split_the_problem_and_plus_inf_rows_never_bind():
    # Two independent 1-variable problems: split only when their rows are
    # in separate groups.
    P = np.eye(2)
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert pm.QpSolver(P, A).n_parts == 1
    assert pm.QpSolver(P, A, groups=[[0], [1]]).n_parts == 2
    solver = pm.QpSolver(P, A, groups=[[1], [0]])
    x, info = solver.solve(np.array([-1.0, -1.0]), np.array([0.5, 0.25]))
    np.testing.assert_allclose(x, [0.5, 0.25], atol=1e-15)
    assert info.active.tolist() == [0, 1]
    # The same rows now absent (+inf): the warm start from rows 0 and 1
    # must not be used with an infinite right-hand side.
    x, info = solver.solve(np.array([-1.0, -1.0]), np.array([np.inf, np.inf]))
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-15)
    assert info.status == "optimal" and len(info.active) == 0
    assert set(info.keys()) == {"status", "iterations", "active", "multipliers", "solve_time"}
    assert info.as_dict()["status"] == "optimal"
    with pytest.raises(KeyError):
        info["x"]


def test_no_constraints_is_the_unconstrained_minimiser():
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    q = np.array([1.0, -1.0])
    x, info = pm.QpSolver(P, np.zeros((0, 2))).solve(q, np.zeros(0))
    np.testing.assert_allclose(x, np.linalg.solve(P, -q), atol=1e-14)
    assert info.status == "optimal" and info.iterations == 0
    np.testing.assert_allclose(pm.solve_qp(P, q), np.linalg.solve(P, -q), atol=1e-14)


# ---- issue 33.8 and 33.9: solve_qp keeps qpsolvers' promises -------------------


def box_qp(n: int):
    """min ½‖x‖² − 10·1ᵀx s.t. x ≤ 1: all n rows active at x = 1, so the
    dual active-set solver needs n iterations (one row added each)."""
    return np.eye(n), np.full(n, -10.0), np.eye(n), np.ones(n)


@pytest.mark.parametrize("n", [999, 1001])
def test_solve_qp_sizes_its_iteration_limit_from_the_problem(n):
    # With the fixed 1000-iteration limit n = 1001 returned None, which a
    # qpsolvers user reads as infeasible.
    P, q, G, h = box_qp(n)
    x = pm.solve_qp(P, q, G=G, h=h)
    assert x is not None
    np.testing.assert_allclose(x, np.ones(n), atol=1e-12)
    x = pm.solve_qp(P, q, ub=h)
    assert x is not None
    np.testing.assert_allclose(x, np.ones(n), atol=1e-12)
    # QpSolver sizes its default the same way, and reports the limit by
    # its status when the caller sets one that is too small.
    x, info = pm.QpSolver(P, G).solve(q, h)
    assert info.status == "optimal" and info.iterations == n
    x, info = pm.QpSolver(P, G, max_iterations=n - 1).solve(q, h)
    assert info.status == "iteration_limit"


def test_solve_qp_raises_at_an_iteration_limit_instead_of_returning_none():
    P, q, G, h = box_qp(20)
    with pytest.raises(RuntimeError, match="iteration limit.*max_iterations = 19") as e:
        pm.solve_qp(P, q, G=G, h=h, max_iterations=19)
    assert "\n" not in str(e.value)
    np.testing.assert_allclose(pm.solve_qp(P, q, G=G, h=h, max_iterations=20), np.ones(20), atol=1e-12)
    # Infeasible is still None.
    assert pm.solve_qp(np.eye(1), np.zeros(1), lb=np.ones(1), ub=np.zeros(1), max_iterations=5) is None
    for bad in (0, -1):
        with pytest.raises(ValueError, match="max_iterations"):
            pm.solve_qp(P, q, G=G, h=h, max_iterations=bad)


def test_infinite_bounds_of_either_sign_do_not_raise():
    """+inf in h or ub and −inf in lb bind nothing; −inf in h or ub and +inf
    in lb are bounds no point meets (Gx ≤ −inf, x ≥ +inf): no solution,
    None, as qpsolvers' solvers answer (they raised before)."""
    P, q = np.eye(2), np.array([-2.0, -2.0])
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert pm.solve_qp(P, q, G=G, h=np.array([-np.inf, 0.5])) is None
    assert pm.solve_qp(P, q, lb=np.array([np.inf, -1.0])) is None
    assert pm.solve_qp(P, q, ub=np.array([-np.inf, 1.0])) is None
    np.testing.assert_allclose(pm.solve_qp(P, q, G=G, h=np.array([np.inf, 0.5])), [2.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(
        pm.solve_qp(P, q, lb=np.array([-np.inf, -1.0]), ub=np.array([np.inf, 1.0])), [2.0, 1.0], atol=1e-12
    )
    # NaN is still no bound at all: an error naming the argument.
    for kw in ({"G": G, "h": np.array([np.nan, 0.5])}, {"lb": np.array([np.nan, 0.0])},
               {"ub": np.array([0.0, np.nan])}):
        name = "h" if "h" in kw else next(iter(kw))
        with pytest.raises(ValueError, match=f"^{name}: .*NaN"):
            pm.solve_qp(P, q, **kw)


def test_an_asymmetric_p_is_reported_as_asymmetric():
    P = np.array([[1.0, 0.5], [0.0, 1.0]])
    for call in (lambda: pm.QpSolver(P, np.ones((1, 2))), lambda: pm.solve_qp(P, np.zeros(2))):
        with pytest.raises(ValueError) as e:
            call()
        message = str(e.value)
        assert message.startswith("P: not symmetric") and "dimensions" not in message, message
        assert "P[1, 0] = 0" in message and "P[0, 1] = 0.5" in message, message
    # Symmetric to rounding (a product) is symmetric.
    M = np.random.default_rng(1).normal(size=(4, 4))
    PP = M @ M.T + np.eye(4)
    PP[0, 1] += 1e-12
    assert pm.solve_qp(PP, np.zeros(4)) is not None


def test_a_singular_semidefinite_p_is_refused_saying_so():
    # qpsolvers' back ends (e.g. Clarabel) accept this P; this solver needs
    # P positive definite and says so rather than only "not positive
    # definite".
    P = np.array([[1.0, 0.0], [0.0, 0.0]])
    for call in (lambda: pm.solve_qp(P, np.zeros(2), lb=-np.ones(2), ub=np.ones(2)),
                 lambda: pm.QpSolver(P, np.eye(2))):
        with pytest.raises(ValueError, match="^P: not positive definite.*semidefinite.*P \\+ εI") as e:
            call()
        assert "\n" not in str(e.value)


def test_a_solver_shared_across_threads_raises_a_clear_error():
    """A solve this large releases the GIL while it holds the solver: a
    second thread's call on the same QpSolver raises RuntimeError saying to
    use one per thread (it was PyO3's bare "Already borrowed")."""
    import threading
    import time

    rng = np.random.default_rng(5)
    n, rows = 300, 3600  # n·(n + rows) ≥ 2**20: the solve is detached
    P = np.eye(n)
    A = rng.normal(size=(rows, n))
    q, b = rng.normal(size=n), np.full(rows, 40.0)  # a few dozen rows violated at x = −q
    solver = pm.QpSolver(P, A)
    errors: list[BaseException] = []
    stop = threading.Event()

    def hammer():
        while not stop.is_set():
            try:
                solver.solve(q, b, warm_start=False)
            except BaseException as e:  # noqa: BLE001 - collected, checked below
                errors.append(e)

    threads = [threading.Thread(target=hammer) for _ in range(2)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 20.0
    while not errors and time.monotonic() < deadline:
        time.sleep(0.01)
    stop.set()
    for t in threads:
        t.join()
    assert errors, "two threads never collided in 20 s"
    for e in errors:
        assert isinstance(e, RuntimeError) and "one QpSolver per thread" in str(e), repr(e)
    # The solver is still usable from one thread.
    x, info = solver.solve(q, b, warm_start=False)
    assert info.status == "optimal"
