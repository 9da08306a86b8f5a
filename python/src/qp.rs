//! `puma_mpc.QpSolver` (the dense dual active-set solver on any strictly
//! convex QP `min ½xᵀPx + qᵀx s.t. Ax ≤ b`, warm-started call to call) and
//! `puma_mpc.solve_qp` (one QP in the argument convention of the
//! `qpsolvers` package).

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use puma_mpc::qp::{
    ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpError, QpInfo as SolveInfo,
    QpSolver as _, QpStatus, RowGroup,
};

use crate::convert::{
    array1, check_finite, contiguous_vector, faer_matrix, floats, index_array, matrix, shape_text,
    value_error, vector, Finite, FloatArray,
};

/// Problems from whose size (n·(n + rows) entries) a solve releases the
/// interpreter. The paper's MPC QP (48 variables, 1956 rows: 96 000
/// entries) solves warm in about 10 µs (examples/python/benchmark.py): too
/// short for another thread to use, and a released call must borrow its
/// arrays through rust-numpy's registry instead of reading them in place.
/// From a million entries a solve takes a hundred microseconds or more.
const DETACH_SIZE: usize = 1 << 20;

/// A set-up error, naming the argument where the core's message would not:
/// a P that is not positive definite is most often a positive semidefinite
/// one that `qpsolvers`' solvers accept, so the message says that this
/// solver needs it strictly convex and how to get there.
fn qp_error(e: QpError) -> PyErr {
    match e {
        QpError::NotPositiveDefinite => value_error(
            "P: not positive definite (its Cholesky factorisation failed): this dual active-set \
             solver needs a strictly convex QP, so a positive semidefinite but singular P, which \
             some qpsolvers back ends accept, is refused; add a small multiple of the identity \
             (P + εI) or use another solver",
        ),
        other => value_error(other.to_string()),
    }
}

/// The default iteration limit for a problem of `n` variables and `rows`
/// rows. Every iteration adds or drops one row, so a solve that activates
/// many rows needs at least that many: the core's fixed 1000 stopped an
/// easy QP of 1001 active bounds (issue 33.8). Twice rows + n leaves room
/// for rows dropped and added again; 1000 stays the floor for small ones.
fn default_max_iterations(n: usize, rows: usize) -> usize {
    rows.saturating_add(n).saturating_mul(2).max(1000)
}

/// `max_iterations=`: None (sized from the problem) or an integer ≥ 1.
fn max_iterations_arg(v: Option<i64>, n: usize, rows: usize) -> PyResult<usize> {
    match v {
        None => Ok(default_max_iterations(n, rows)),
        Some(v) => usize::try_from(v)
            .ok()
            .filter(|&v| v >= 1)
            .ok_or_else(|| value_error(format!("max_iterations must be ≥ 1 or None, got {v}"))),
    }
}

/// P as an n×n matrix (argument `P`), square, of at least one variable and
/// symmetric. Checked here, before the solver, whose error for an
/// asymmetric P is a `Dimension` one ("dimensions disagree"), which sent
/// users looking at the shapes (issue 33.9). Same tolerance as the solver:
/// a P formed as a product is symmetric only to rounding.
pub fn hessian(p: &FloatArray<'_>) -> PyResult<(usize, faer::Mat<f64>)> {
    let (r, c) = matrix(p, "P", None)?;
    if r != c || r == 0 {
        return Err(value_error(format!(
            "P: expected a square matrix of at least one variable, got shape {}",
            shape_text(&p.shape())
        )));
    }
    let v = p.as_slice();
    let scale = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for i in 0..r {
        for j in 0..i {
            let (a, b) = (v[i * r + j], v[j * r + i]);
            if (a - b).abs() > 1e-9 * scale {
                return Err(value_error(format!(
                    "P: not symmetric: P[{i}, {j}] = {a} but P[{j}, {i}] = {b}"
                )));
            }
        }
    }
    Ok((r, faer_matrix(r, r, v)))
}

/// `groups=`: None, or lists of row indices (each sorted here).
pub fn row_groups(groups: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<RowGroup>> {
    let Some(groups) = groups.filter(|g| !g.is_none()) else {
        return Ok(Vec::new());
    };
    let bad = || value_error("groups: expected a list of lists of row indices (integers ≥ 0)");
    let mut out = Vec::new();
    for group in groups.try_iter().map_err(|_| bad())? {
        let mut rows: Vec<usize> = Vec::new();
        for r in group?.try_iter().map_err(|_| bad())? {
            let r = r?;
            if r.is_instance_of::<pyo3::types::PyBool>() {
                return Err(bad());
            }
            rows.push(r.extract::<usize>().map_err(|_| bad())?);
        }
        rows.sort_unstable();
        out.push(RowGroup { rows });
    }
    Ok(out)
}

/// What one solve reported: `status`, `iterations`, `active` (the active
/// rows, ascending), `multipliers` (λ ≥ 0 of those rows:
/// `Px + q + Σ λ_r A_rᵀ = 0`), `solve_time` [s]. Attributes, or keys as
/// in a dict (`info["status"]`).
#[pyclass(module = "puma_mpc", frozen)]
pub struct QpInfo {
    status: QpStatus,
    iterations: usize,
    active: Vec<usize>,
    multipliers: Vec<f64>,
    solve_time: f64,
}

const INFO_KEYS: [&str; 5] = [
    "status",
    "iterations",
    "active",
    "multipliers",
    "solve_time",
];

#[pymethods]
impl QpInfo {
    /// `optimal`, `infeasible`, `iteration_limit` or `numerical`.
    #[getter]
    fn status(&self) -> &'static str {
        self.status.as_str()
    }

    /// Iterations (rows added or dropped).
    #[getter]
    fn iterations(&self) -> usize {
        self.iterations
    }

    /// The active rows of A at the solution, ascending.
    #[getter]
    fn active<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        index_array(py, &self.active)
    }

    /// The multipliers of the active rows, in the same order.
    #[getter]
    fn multipliers<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, &self.multipliers)
    }

    /// The solver's own wall time of the solve [s].
    #[getter]
    fn solve_time(&self) -> f64 {
        self.solve_time
    }

    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        Ok(match key {
            "status" => self.status().into_pyobject(py)?.into_any(),
            "iterations" => self.iterations.into_pyobject(py)?.into_any(),
            "active" => self.active(py),
            "multipliers" => self.multipliers(py),
            "solve_time" => self.solve_time.into_pyobject(py)?.into_any(),
            other => {
                return Err(pyo3::exceptions::PyKeyError::new_err(other.to_string()));
            }
        })
    }

    /// The keys of `info[...]`.
    fn keys<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, INFO_KEYS)
    }

    /// Everything as a dict.
    fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for k in INFO_KEYS {
            d.set_item(k, self.__getitem__(py, k)?)?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "QpInfo(status={:?}, iterations={}, active={:?}, solve_time={:.3e})",
            self.status.as_str(),
            self.iterations,
            self.active,
            self.solve_time
        )
    }
}

/// The dense dual active-set solver, set up once for P and A.
#[pyclass(module = "puma_mpc")]
pub struct QpSolver {
    solver: ActiveSetSolver,
    n_var: usize,
    n_rows: usize,
    theta: Vec<f64>,
    /// The last solve ended optimal (the next may start from its active
    /// set).
    warm: bool,
}

impl QpSolver {
    /// One solve on checked slices, run through `call` (which may release
    /// the interpreter around it).
    fn solve_slices(
        &mut self,
        q: &[f64],
        b: &[f64],
        warm_start: bool,
        call: impl FnOnce(&mut (dyn FnMut() -> SolveInfo + Send)) -> SolveInfo,
    ) -> SolveInfo {
        // A warm start re-solves on the last active set, which needs its
        // rows' right-hand sides finite.
        let warm =
            warm_start && self.warm && self.solver.active_rows().iter().all(|&r| b[r].is_finite());
        let solver = &mut self.solver;
        let theta = &mut self.theta;
        let info = call(&mut || solver.solve(q, &DenseRhs(b), warm, theta));
        self.warm = info.status == QpStatus::Optimal;
        info
    }
}

#[pymethods]
impl QpSolver {
    /// Sets the solver up for `P` (n×n, symmetric positive definite) and
    /// `A` (rows×n): factors P, splits the problem into independent parts
    /// when its structure allows. `groups`: a partition of A's rows into
    /// lists of row indices (the Rust API's row groups: rows of one group
    /// stay in one part); default one group of all rows. The keywords are
    /// the solver's settings.
    #[new]
    #[pyo3(signature = (P, A, groups = None, *, max_iterations = None, primal_tol = 1e-9,
                        dependency_tol = 1e-10, split = true, refresh_interval = 100_000))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn new(
        P: &Bound<'_, PyAny>,
        A: &Bound<'_, PyAny>,
        groups: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<i64>,
        primal_tol: f64,
        dependency_tol: f64,
        split: bool,
        refresh_interval: i64,
    ) -> PyResult<Self> {
        let count = |v: i64, name: &str| {
            usize::try_from(v).map_err(|_| value_error(format!("{name} must be ≥ 1, got {v}")))
        };
        let refresh_interval = count(refresh_interval, "refresh_interval")?;
        let groups = row_groups(groups)?;
        let p = floats(P, "P", Finite::All)?;
        let (n, hessian) = hessian(&p)?;
        let a = floats(A, "A", Finite::All)?;
        let (rows, _) = matrix(&a, "A", Some(n))?;
        let max_iterations = max_iterations_arg(max_iterations, n, rows)?;
        let data = QpData {
            hessian,
            constraints: faer_matrix(rows, n, a.as_slice()),
            row_groups: groups,
        };
        let settings = ActiveSetSettings {
            max_iterations,
            primal_tol,
            dependency_tol,
            split,
            refresh_interval,
        };
        let solver = ActiveSetSolver::new(&data, settings).map_err(qp_error)?;
        Ok(QpSolver {
            solver,
            n_var: n,
            n_rows: rows,
            theta: vec![0.0; n],
            warm: false,
        })
    }

    /// Solves for the linear term `q` (n,) and the right-hand side `b`
    /// (rows,; `+inf` for a row that never binds), starting from the last
    /// solve's active set when it was optimal (`warm_start=False`: from
    /// scratch). Returns `(x, info)`.
    #[pyo3(signature = (q, b, *, warm_start = true))]
    fn solve<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        b: &Bound<'py, PyAny>,
        warm_start: bool,
    ) -> PyResult<(Bound<'py, PyAny>, QpInfo)> {
        // A large solve releases the interpreter while it holds the solver
        // mutably; a second thread's call then finds it borrowed. PyO3's own
        // error says only "Already borrowed" (issue 33.9): say what it means.
        let mut this = slf.try_borrow_mut().map_err(|_| {
            pyo3::exceptions::PyRuntimeError::new_err(
                "QpSolver.solve: this QpSolver is in use by another thread (a solve releases the \
                 GIL); it holds one warm start and is not shared: use one QpSolver per thread",
            )
        })?;
        let this = &mut *this;
        let detach = this.n_var * (this.n_var + this.n_rows) >= DETACH_SIZE;
        // In place without rust-numpy's borrow registry when the arrays are
        // already C-contiguous float64 vectors: the interpreter stays
        // attached and the solve runs no Python code.
        // SAFETY: not detached below while the slices are held (`!detach`).
        let in_place = (!detach)
            .then(|| unsafe {
                contiguous_vector(q, this.n_var).zip(contiguous_vector(b, this.n_rows))
            })
            .flatten();
        let info = match in_place {
            Some((q, b)) => {
                check_finite(q, &[q.len()], "q", Finite::All)?;
                check_finite(b, &[b.len()], "b", Finite::OrPlusInf)?;
                this.solve_slices(q, b, warm_start, |run| run())
            }
            None => {
                let qa = floats(q, "q", Finite::All)?;
                let q = vector(&qa, "q", this.n_var)?;
                let ba = floats(b, "b", Finite::OrPlusInf)?;
                let b = vector(&ba, "b", this.n_rows)?;
                if detach {
                    this.solve_slices(q, b, warm_start, |run| py.detach(run))
                } else {
                    this.solve_slices(q, b, warm_start, |run| run())
                }
            }
        };
        Ok((
            array1(py, &this.theta),
            QpInfo {
                status: info.status,
                iterations: info.iterations,
                active: this.solver.active_rows().to_vec(),
                multipliers: this.solver.active_multipliers().to_vec(),
                solve_time: info.solve_time.as_secs_f64(),
            },
        ))
    }

    /// The next solve starts from scratch.
    fn reset(&mut self) {
        self.warm = false;
    }

    /// The number of variables n.
    #[getter]
    fn n_var(&self) -> usize {
        self.n_var
    }

    /// The number of rows of A.
    #[getter]
    fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// The number of independent parts the QP was split into.
    #[getter]
    fn n_parts(&self) -> usize {
        self.solver.n_parts()
    }

    fn __repr__(&self) -> String {
        format!(
            "QpSolver(n_var={}, n_rows={}, parts={})",
            self.n_var,
            self.n_rows,
            self.solver.n_parts()
        )
    }
}

/// Rows of a constraint matrix given as (rows, n) or, for one row, (n,).
fn constraint_rows(m: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<(usize, Vec<f64>)> {
    let a = floats(m, name, Finite::All)?;
    let rows = match &*a.shape() {
        [c] if *c == n => 1,
        _ => matrix(&a, name, Some(n))?.0,
    };
    Ok((rows, a.as_slice().to_vec()))
}

/// A right-hand side of `rows` values ((rows,), or a number for one row).
fn rhs_values(v: &Bound<'_, PyAny>, name: &str, rows: usize, finite: Finite) -> PyResult<Vec<f64>> {
    let a = floats(v, name, finite)?;
    match &*a.shape() {
        [] if rows == 1 => Ok(a.as_slice().to_vec()),
        _ => Ok(vector(&a, name, rows)?.to_vec()),
    }
}

/// `min ½xᵀPx + qᵀx` s.t. `Gx ≤ h`, `Ax = b`, `lb ≤ x ≤ ub`, in the
/// argument convention of `qpsolvers.solve_qp`; `x`, or None when the
/// problem is infeasible. A solve that stops short of optimal for another
/// reason raises: a qpsolvers user reads None as infeasible, and an
/// iteration limit says nothing about feasibility (issue 33.8).
#[pyfunction]
#[pyo3(signature = (P, q, G = None, h = None, A = None, b = None, lb = None, ub = None, *,
                    max_iterations = None))]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn solve_qp<'py>(
    py: Python<'py>,
    P: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    G: Option<&Bound<'py, PyAny>>,
    h: Option<&Bound<'py, PyAny>>,
    A: Option<&Bound<'py, PyAny>>,
    b: Option<&Bound<'py, PyAny>>,
    lb: Option<&Bound<'py, PyAny>>,
    ub: Option<&Bound<'py, PyAny>>,
    max_iterations: Option<i64>,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    let none = |o: Option<&Bound<'py, PyAny>>| o.filter(|v| !v.is_none()).cloned();
    let p = floats(P, "P", Finite::All)?;
    let (n, hessian) = hessian(&p)?;
    let qa = floats(q, "q", Finite::All)?;
    let q = vector(&qa, "q", n)?.to_vec();
    // Ω and ω, row by row.
    let mut omega_rows: Vec<f64> = Vec::new();
    let mut omega: Vec<f64> = Vec::new();
    // A bound of the infinity of the wrong sign (h or ub −inf, lb +inf).
    let mut unmeetable = false;
    match (none(G), none(h)) {
        (Some(g), Some(hv)) => {
            let (rows, data) = constraint_rows(&g, "G", n)?;
            let hv = rhs_values(&hv, "h", rows, Finite::NotNan)?;
            for r in 0..rows {
                // +inf: no bound; −inf: a bound no x meets (G_r x ≤ −inf),
                // so no solution, None, as qpsolvers' solvers answer
                // (issue 33.9: it raised). Reading it as "no bound" would
                // return a point that breaks the stated constraint.
                unmeetable |= hv[r] == f64::NEG_INFINITY;
                if hv[r].is_finite() {
                    omega_rows.extend_from_slice(&data[r * n..(r + 1) * n]);
                    omega.push(hv[r]);
                }
            }
        }
        (None, None) => {}
        _ => return Err(value_error("G and h: give both or neither")),
    }
    match (none(A), none(b)) {
        (Some(a), Some(bv)) => {
            let (rows, data) = constraint_rows(&a, "A", n)?;
            let bv = rhs_values(&bv, "b", rows, Finite::All)?;
            for r in 0..rows {
                let row = &data[r * n..(r + 1) * n];
                omega_rows.extend_from_slice(row);
                omega.push(bv[r]);
                omega_rows.extend(row.iter().map(|v| -v));
                omega.push(-bv[r]);
            }
        }
        (None, None) => {}
        _ => return Err(value_error("A and b: give both or neither")),
    }
    if let Some(l) = none(lb) {
        let a = floats(&l, "lb", Finite::NotNan)?;
        for (i, &v) in vector(&a, "lb", n)?.iter().enumerate() {
            // −inf: no bound; +inf: x_i ≥ +inf, no solution (as h's −inf).
            unmeetable |= v == f64::INFINITY;
            if v.is_finite() {
                omega_rows.extend((0..n).map(|c| if c == i { -1.0 } else { 0.0 }));
                omega.push(-v);
            }
        }
    }
    if let Some(u) = none(ub) {
        let a = floats(&u, "ub", Finite::NotNan)?;
        for (i, &v) in vector(&a, "ub", n)?.iter().enumerate() {
            unmeetable |= v == f64::NEG_INFINITY;
            if v.is_finite() {
                omega_rows.extend((0..n).map(|c| if c == i { 1.0 } else { 0.0 }));
                omega.push(v);
            }
        }
    }
    let rows = omega.len();
    let max_iterations = max_iterations_arg(max_iterations, n, rows)?;
    let data = QpData {
        hessian,
        constraints: faer_matrix(rows, n, &omega_rows),
        row_groups: vec![],
    };
    let settings = ActiveSetSettings {
        max_iterations,
        ..ActiveSetSettings::default()
    };
    let mut solver = ActiveSetSolver::new(&data, settings).map_err(qp_error)?;
    if unmeetable {
        // After the set-up, so that a bad P is still reported as such.
        return Ok(None);
    }
    let mut x = vec![0.0; n];
    let mut run = || solver.solve(&q, &DenseRhs(&omega), false, &mut x);
    let info = if n * (n + rows) >= DETACH_SIZE {
        py.detach(run)
    } else {
        run()
    };
    match info.status {
        QpStatus::Optimal => Ok(Some(array1(py, &x))),
        QpStatus::Infeasible => Ok(None),
        QpStatus::IterationLimit => Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
            "solve_qp: stopped at the iteration limit (max_iterations = {max_iterations}, \
             {rows} rows, {n} variables) before an optimum, which says nothing about \
             feasibility; pass a larger max_iterations"
        ))),
        other => Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
            "solve_qp: the solver stopped short of optimal ({}) after {} iterations; the \
             problem may be ill-conditioned",
            other.as_str(),
            info.iterations
        ))),
    }
}
