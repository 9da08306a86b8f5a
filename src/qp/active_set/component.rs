//! The Goldfarb–Idnani dual iteration on one independent part of the QP.
//!
//! Internally the rows are read in GI's `nᵀθ ≥ b` form with `n = −Ω_r`,
//! `b = −ω_r`, so the algorithm below is the paper's (Goldfarb & Idnani 1983,
//! as in quadprog): with `P = L Lᵀ` and the active normals N,
//! `L⁻¹ N = Q [R; 0]`, the solver keeps `J = L⁻ᵀ Q` (n × n) and R (upper
//! triangular). For a violated row p, `d = Jᵀ n_p` gives the primal step
//! direction `z = J₂ d₂` (the part of `P⁻¹ n_p` orthogonal to the active
//! normals) and the dual one `r = R⁻¹ d₁`. Adding a row rotates d with Givens
//! rotations and appends a column to R; dropping one removes a column of R and
//! restores its triangle with Givens rotations; both rotate J's columns alike.
//! Nothing is refactored: J and R depend only on the active set, so a warm
//! start reuses them as the previous sample left them.

use crate::qp::row_search::TailNodes;
use crate::qp::{ConstraintRhs, QpStatus};

use super::dense::{self, at, column_pair, dot, Givens};
use super::settings::ActiveSetSettings;

/// Groups with fewer rows are scanned row by row, larger ones column by
/// column (vectorised across rows).
const SMALL_GROUP: usize = 16;

/// The rows of one row group inside a part: `start..end` of the part's rows.
#[derive(Clone, Debug)]
pub struct LocalGroup {
    start: usize,
    end: usize,
    /// `(first, stride)` when the group's global rows are `first + stride·k`
    /// in order (a block's rows of one joint): ω is then read without the
    /// index list ([`ConstraintRhs::values_strided`]).
    global_stride: Option<(usize, usize)>,
    /// The group's rows from some position on as a quadratic polynomial of
    /// the position, when they are one.
    pub tail: Option<QuadraticTail>,
}

/// Rows `first..end` of a group (local indices) whose values `Ω_t x` are,
/// for every x, a quadratic polynomial in the position t: a predictive
/// controller's output rows once its moves stop (see
/// [`crate::qp::row_search`]). A scan of such a group with a plain ω
/// evaluates the polynomial (three dot products, then two multiply-adds a
/// row) instead of one dot product per row.
///
/// The polynomial is used only to choose a row. The row chosen is evaluated
/// exactly, and a group whose polynomial estimate comes within
/// `deviation · ‖x‖∞` of a decision is scanned exactly, so which rows are
/// violated beyond the tolerance is decided on the rows themselves, never
/// on the polynomial.
#[derive(Clone, Debug)]
pub struct QuadraticTail {
    /// First local row of the tail; the tail ends with its group.
    pub first: usize,
    /// The three rows (3 × n, row-major) whose products with x are the
    /// Newton coefficients `(f(a), d1, d2)` of `t ↦ Ω_t x`.
    coefficients: Vec<f64>,
    /// `t − a` and `(t − a)(t − b)` at each position t of the tail, so
    /// that `f(t) = f(a) + d1·linear[t] + d2·quadratic[t]` is two
    /// multiply-adds a row.
    linear: Vec<f64>,
    quadratic: Vec<f64>,
    /// A bound on `|Ω_t x − f(t)| / ‖x‖∞` over the tail: the largest
    /// `‖Ω_t − Q_t‖₁` of the rows against their polynomial (as evaluated in
    /// floating point), with an allowance for the rounding of both
    /// evaluations.
    pub deviation: f64,
}

/// Groups shorter than this get no quadratic tail: a direct scan of them
/// is as cheap.
pub const MIN_TAIL_GROUP: usize = 2 * SMALL_GROUP;

/// Relative size of the third differences below which rows are taken as
/// quadratic in their position. This only chooses where a tail starts; its
/// measured `deviation` is what keeps decisions exact.
const TAIL_DETECTION_TOL: f64 = 1e-9;

/// Largest accepted `deviation` relative to the rows' size: a tail that
/// fits worse is not worth its fallback scans.
const TAIL_MAX_DEVIATION: f64 = 1e-10;

impl QuadraticTail {
    /// The longest quadratic tail of the group whose rows (row-major, n
    /// wide) are `rows`, with local rows starting at `start`; `None` when it
    /// would be shorter than [`SMALL_GROUP`] rows or fits badly.
    fn detect(rows: &[f64], n: usize, start: usize) -> Option<QuadraticTail> {
        let len = rows.len() / n.max(1);
        if n == 0 || len < MIN_TAIL_GROUP {
            return None;
        }
        let at = |t: usize, k: usize| rows[t * n + k];
        let scale: Vec<f64> = (0..n)
            .map(|k| (0..len).map(|t| at(t, k).abs()).fold(0.0, f64::max))
            .collect();
        // The tail starts after the last window of four rows whose third
        // difference does not vanish.
        let mut tail_start = 0;
        for t in (0..len - 3).rev() {
            let bent = (0..n).any(|k| {
                let d3 = at(t + 3, k) - 3.0 * at(t + 2, k) + 3.0 * at(t + 1, k) - at(t, k);
                d3.is_nan() || d3.abs() > TAIL_DETECTION_TOL * scale[k]
            });
            if bent {
                tail_start = t + 1;
                break;
            }
        }
        if len - tail_start < SMALL_GROUP {
            return None;
        }
        let nodes = TailNodes::of_tail(0, len - tail_start)?;
        let row = |p: usize| &rows[(tail_start + p) * n..(tail_start + p + 1) * n];
        let mut coefficients = vec![0.0; 3 * n];
        for k in 0..n {
            let (fa, d1, d2) = nodes.newton(row(nodes.a)[k], row(nodes.b)[k], row(nodes.c)[k]);
            coefficients[k] = fa;
            coefficients[n + k] = d1;
            coefficients[2 * n + k] = d2;
        }
        let positions = 0..len - tail_start;
        let tail = QuadraticTail {
            first: start + tail_start,
            coefficients,
            linear: positions.clone().map(|t| (t - nodes.a) as f64).collect(),
            quadratic: positions
                .map(|t| (t - nodes.a) as f64 * (t as f64 - nodes.b as f64))
                .collect(),
            deviation: 0.0,
        };
        let mut worst: f64 = 0.0;
        let mut size: f64 = 0.0;
        for p in 0..len - tail_start {
            let r = row(p);
            let mut off = 0.0;
            let mut norm = 0.0;
            for (k, &v) in r.iter().enumerate() {
                let c = &tail.coefficients;
                let fitted = tail.evaluate(p, c[k], c[n + k], c[2 * n + k]);
                off += (v - fitted).abs();
                norm += v.abs();
            }
            worst = worst.max(off);
            size = size.max(norm);
        }
        if worst.is_nan() || worst > TAIL_MAX_DEVIATION * size {
            return None;
        }
        // Rounding: a dot product of n terms and the Newton evaluation
        // (whose coefficients, multiplied by positions up to the tail's
        // length squared, stay of the rows' size) each err by a few n·ε of
        // ‖Ω_t‖₁ ‖x‖∞; 1e-12 covers both for n up to thousands.
        Some(QuadraticTail {
            deviation: worst + 1e-12 * size,
            ..tail
        })
    }

    /// `f(p)` at position p of the tail from the Newton coefficients, as
    /// the scan evaluates it.
    #[inline(always)]
    fn evaluate(&self, p: usize, fa: f64, d1: f64, d2: f64) -> f64 {
        fa + d1 * self.linear[p] + d2 * self.quadratic[p]
    }
}

/// The constant data of one part.
#[derive(Clone, Debug)]
pub struct PartData {
    /// Global indices of the variables, ascending.
    vars: Vec<usize>,
    /// `J₀ = L⁻ᵀ`, upper triangular, column-major n × n.
    j0: Vec<f64>,
    /// Its non-zeros, when they are few (the unconstrained minimiser then
    /// touches only them).
    j0_sparse: Option<dense::SparseUpper>,
    /// The part's rows of Ω restricted to its variables, row-major, ordered
    /// group by group, each group in its own order (for single rows).
    rows: Vec<f64>,
    /// The same, column-major (for scans: a scan is a product `Ω x` done
    /// column by column, which vectorises across rows). Kept current only
    /// for the rows of groups of at least [`SMALL_GROUP`] rows, the only
    /// ones scanned that way.
    cols: Vec<f64>,
    /// The global row index of each local row.
    row_global: Vec<usize>,
    pub groups: Vec<LocalGroup>,
    /// The index into `groups` of each local row.
    row_group: Vec<u32>,
    /// The index of each group among the QP's row groups (what
    /// [`ConstraintRhs::most_violated_in`] takes), in `groups` order.
    group_global: Vec<usize>,
}

/// Everything a solve of one part changes; sized at construction.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// `J = L⁻ᵀ Q`, column-major n × n.
    j: Vec<f64>,
    /// R, column-major n × n; the leading `n_active` square is used.
    r: Vec<f64>,
    /// Local rows of the active set, in factor order.
    active: Vec<usize>,
    n_active: usize,
    pub is_active: Vec<bool>,
    /// Multipliers of the active rows (factor order), plus one for the row
    /// being added.
    u: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    dual_step: Vec<f64>,
    tmp: Vec<f64>,
    pub x: Vec<f64>,
    x_unconstrained: Vec<f64>,
    q: Vec<f64>,
    /// ω of rows scanned in this solve; valid for groups with `omega_cached`.
    omega: Vec<f64>,
    /// `Ω_r x − ω_r` of a group being scanned.
    violation: Vec<f64>,
    pub omega_cached: Vec<bool>,
    /// The right-hand side's answer for each group in the current search
    /// (`None`: no structured search, scan the group).
    found: Vec<Option<(usize, f64)>>,
    /// False after a numerical failure: the next solve starts cold.
    factor_valid: bool,
    /// Givens updates of J since it was last rebuilt from J₀.
    updates: usize,
    /// The active rows while the factor is rebuilt, or the rows waiting to be
    /// added back after a row change (the first `n_pending`).
    rebuild_rows: Vec<usize>,
    n_pending: usize,
}

/// One independent part: its data and its workspace.
#[derive(Clone, Debug)]
pub struct Part {
    pub n: usize,
    pub data: PartData,
    pub ws: Workspace,
}

/// A row chosen to enter: local index and its ω.
#[derive(Clone, Copy, Debug)]
pub struct Candidate {
    pub row: usize,
    pub omega: f64,
}

/// How one part's solve ended.
#[derive(Clone, Copy, Debug)]
pub struct PartOutcome {
    pub status: QpStatus,
    pub iterations: usize,
}

impl Part {
    /// Sets up a part from its Hessian block (column-major, n × n, lower
    /// triangle read), its rows (row-major over its variables, in group
    /// order), and the groups. `None` when the block is not positive definite.
    pub fn new(
        vars: Vec<usize>,
        mut hessian: Vec<f64>,
        rows: Vec<f64>,
        row_global: Vec<usize>,
        groups: Vec<(usize, std::ops::Range<usize>)>,
    ) -> Option<Part> {
        let n = vars.len();
        dense::cholesky_in_place(&mut hessian, n)?;
        let j0 = dense::inverse_transposed_factor(&hessian, n);
        if j0.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let n_rows = row_global.len();
        let n_groups = groups.len();
        let group_global = groups.iter().map(|(g, _)| *g).collect();
        let mut row_group = vec![0u32; n_rows];
        for (g, (_, range)) in groups.iter().enumerate() {
            for r in range.clone() {
                row_group[r] = u32::try_from(g).ok()?;
            }
        }
        let groups = groups
            .into_iter()
            .map(|(_, range)| {
                let global = &row_global[range.clone()];
                let global_stride = match global {
                    [] => None,
                    [first] => Some((*first, 1)),
                    [first, second, ..] => second
                        .checked_sub(*first)
                        .filter(|&d| d > 0)
                        .filter(|&d| global.iter().enumerate().all(|(k, &r)| r == first + d * k))
                        .map(|d| (*first, d)),
                };
                LocalGroup {
                    start: range.start,
                    end: range.end,
                    global_stride,
                    tail: QuadraticTail::detect(
                        &rows[range.start * n..range.end * n],
                        n,
                        range.start,
                    ),
                }
            })
            .collect();
        Some(Part {
            n,
            ws: Workspace {
                j: j0.clone(),
                r: vec![0.0; n * n],
                active: vec![0; n],
                n_active: 0,
                is_active: vec![false; n_rows],
                u: vec![0.0; n + 1],
                d: vec![0.0; n],
                z: vec![0.0; n],
                dual_step: vec![0.0; n],
                tmp: vec![0.0; n],
                x: vec![0.0; n],
                x_unconstrained: vec![0.0; n],
                q: vec![0.0; n],
                omega: vec![0.0; n_rows],
                violation: vec![0.0; n_rows],
                omega_cached: vec![false; n_groups],
                found: vec![None; n_groups],
                factor_valid: true,
                updates: 0,
                rebuild_rows: vec![0; n],
                n_pending: 0,
            },
            data: PartData {
                vars,
                j0_sparse: dense::SparseUpper::of(&j0, n),
                j0,
                cols: (0..n)
                    .flat_map(|c| (0..n_rows).map(move |r| (r, c)))
                    .map(|(r, c)| rows[r * n + c])
                    .collect(),
                rows,
                row_global,
                groups,
                row_group,
                group_global,
            },
        })
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.data.row_global.len()
    }

    /// Number of row groups with a quadratic tail.
    pub fn n_quadratic_tails(&self) -> usize {
        self.data.groups.iter().filter(|g| g.tail.is_some()).count()
    }

    /// Global variable indices.
    pub fn vars(&self) -> &[usize] {
        &self.data.vars
    }

    /// Overwrites local row `local` from the whole global row `row`
    /// (length n_var of the QP; the caller has checked that it has no
    /// non-zero outside the part): the part's variables are gathered from it
    /// (copied directly when the part holds every variable in order). If the
    /// row is in the kept factor, it is dropped from it and queued to be
    /// added back with its new normal by [`Part::refresh_changed_rows`].
    pub fn overwrite_row_from(&mut self, local: usize, row: &[f64]) {
        let n = self.n;
        let n_rows = self.data.row_global.len();
        self.drop_stale_tail(local);
        let dst = &mut self.data.rows[local * n..(local + 1) * n];
        if row.len() == n {
            // One part of all variables: vars = 0..n.
            dst.copy_from_slice(row);
        } else {
            for (d, &v) in dst.iter_mut().zip(&self.data.vars) {
                *d = row[v];
            }
        }
        // The column-major copy is read only by the column sweeps of large
        // groups (the torque rows' groups have m − 1 rows: row by row).
        let g = self.data.row_group[local] as usize;
        let group = &self.data.groups[g];
        if group.end - group.start >= SMALL_GROUP {
            let src = &self.data.rows[local * n..(local + 1) * n];
            let dst = self.data.cols[local..].iter_mut().step_by(n_rows);
            for (d, &x) in dst.zip(src) {
                *d = x;
            }
        }
        self.requeue_if_active(local);
    }

    /// The polynomial of a quadratic tail was fitted to the old rows: a
    /// changed row inside it ends it.
    fn drop_stale_tail(&mut self, local: usize) {
        let g = self.data.row_group[local] as usize;
        let group = &mut self.data.groups[g];
        if group.tail.as_ref().is_some_and(|t| local >= t.first) {
            group.tail = None;
        }
    }

    /// A changed row in the kept factor is dropped from it and queued to be
    /// added back by [`Part::refresh_changed_rows`].
    fn requeue_if_active(&mut self, local: usize) {
        let n = self.n;
        let ws = &mut self.ws;
        if ws.is_active[local] {
            let pos = ws.active[..ws.n_active]
                .iter()
                .position(|&r| r == local)
                .expect("an active row is in the factor");
            ws.drop_row(n, pos);
            ws.rebuild_rows[ws.n_pending] = local;
            ws.n_pending += 1;
        }
    }

    /// Adds the rows dropped by [`Part::overwrite_row_from`] back to the factor
    /// with their new normals (in the order they were changed), so a warm
    /// start keeps the active set across a change of rows. A row that is now
    /// linearly dependent on the others is left out (it re-enters through
    /// the iteration if it is violated).
    pub fn refresh_changed_rows(&mut self, dependency_tol: f64) {
        let n = self.n;
        let ws = &mut self.ws;
        for i in 0..ws.n_pending {
            let row = ws.rebuild_rows[i];
            let a = self.data.row(n, row);
            for c in 0..n {
                ws.d[c] = -dot(&ws.j[c * n..(c + 1) * n], a);
            }
            let k = ws.n_active;
            let free: f64 = ws.d[k..].iter().map(|v| v * v).sum();
            let all: f64 = free + ws.d[..k].iter().map(|v| v * v).sum::<f64>();
            if free > dependency_tol.powi(2) * all && all > 0.0 {
                ws.add_row(n, row, 0.0);
            }
        }
        ws.n_pending = 0;
    }

    /// The active rows (global indices) and their multipliers, factor order.
    pub fn active(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.ws.active[..self.ws.n_active]
            .iter()
            .zip(&self.ws.u)
            .map(|(&r, &u)| (self.data.row_global[r], u))
    }

    /// Solves this part for the global linear term `q`, writing its variables
    /// of `theta` (global). `local_row` maps a global row to its index in its
    /// part. `theta` doubles as the point handed to
    /// [`ConstraintRhs::most_violated_in`], whose groups here touch only this
    /// part's variables.
    pub fn solve(
        &mut self,
        q: &[f64],
        rhs: &dyn ConstraintRhs,
        warm_start: bool,
        theta: &mut [f64],
        local_row: &[u32],
        settings: &ActiveSetSettings,
    ) -> PartOutcome {
        let n = self.n;
        let (data, ws) = (&self.data, &mut self.ws);
        for (ql, &v) in ws.q.iter_mut().zip(&data.vars) {
            *ql = q[v];
        }
        match &data.j0_sparse {
            Some(sparse) => {
                sparse.unconstrained_minimiser(&ws.q, &mut ws.tmp, &mut ws.x_unconstrained)
            }
            None => dense::unconstrained_minimiser(
                &data.j0,
                n,
                &ws.q,
                &mut ws.tmp,
                &mut ws.x_unconstrained,
            ),
        }
        ws.omega_cached.fill(false);
        if !warm_start || !ws.factor_valid {
            ws.reset(data);
        } else if ws.updates >= settings.refresh_interval {
            ws.rebuild(data, settings.dependency_tol);
        }
        ws.establish_warm_point(data, rhs);

        let mut iterations = 0;
        let status = 'outer: loop {
            if ws.x.iter().any(|v| !v.is_finite()) {
                break QpStatus::Numerical;
            }
            ws.scatter(data, theta);
            let Some(cand) = ws.most_violated(data, rhs, theta, local_row, settings.primal_tol)
            else {
                break QpStatus::Optimal;
            };
            let a_p = data.row(n, cand.row);
            // GI step 2 for row p: partial (dropping) steps until p is added.
            let mut u_p = 0.0;
            loop {
                if iterations >= settings.max_iterations {
                    break 'outer QpStatus::IterationLimit;
                }
                iterations += 1;
                let k = ws.n_active;
                // d = Jᵀ n_p with n_p = −Ω_p.
                for c in 0..n {
                    ws.d[c] = -dot(&ws.j[c * n..(c + 1) * n], a_p);
                }
                let norm2_free: f64 = ws.d[k..].iter().map(|v| v * v).sum();
                let norm2_all: f64 = norm2_free + ws.d[..k].iter().map(|v| v * v).sum::<f64>();
                ws.solve_dual_step(n);
                // t1: the largest dual step keeping the active multipliers ≥ 0;
                // ties go to the earliest row in factor order.
                let mut t1 = f64::INFINITY;
                let mut leaving = None;
                for i in 0..k {
                    let r = ws.dual_step[i];
                    if r > 0.0 {
                        let t = ws.u[i] / r;
                        if t < t1 {
                            t1 = t;
                            leaving = Some(i);
                        }
                    }
                }
                // A row whose normal lies (numerically) in the span of the
                // active normals has no primal direction: z = 0.
                let dependent =
                    norm2_free <= settings.dependency_tol.powi(2) * norm2_all || norm2_all == 0.0;
                let slack = cand.omega - dot(a_p, &ws.x); // nᵀx − b, < 0 while violated
                let t2 = if dependent {
                    f64::INFINITY
                } else {
                    -slack / norm2_free
                };
                let Some(l) = leaving.filter(|_| t1 < t2) else {
                    if dependent {
                        // No primal and no dual step: the dual is unbounded.
                        break 'outer QpStatus::Infeasible;
                    }
                    // Full step: x moves onto row p, which enters.
                    ws.primal_direction(n);
                    for (xi, zi) in ws.x.iter_mut().zip(&ws.z) {
                        *xi += t2 * zi;
                    }
                    for i in 0..k {
                        ws.u[i] = (ws.u[i] - t2 * ws.dual_step[i]).max(0.0);
                    }
                    ws.add_row(n, cand.row, u_p + t2);
                    break;
                };
                // Partial step of length t1, then row l leaves.
                if !dependent {
                    ws.primal_direction(n);
                    for (xi, zi) in ws.x.iter_mut().zip(&ws.z) {
                        *xi += t1 * zi;
                    }
                }
                for i in 0..k {
                    ws.u[i] = (ws.u[i] - t1 * ws.dual_step[i]).max(0.0);
                }
                u_p += t1;
                ws.drop_row(n, l);
            }
        };
        if status == QpStatus::Numerical {
            ws.factor_valid = false;
        }
        ws.scatter(data, theta);
        PartOutcome { status, iterations }
    }
}

impl PartData {
    #[inline]
    pub fn row(&self, n: usize, r: usize) -> &[f64] {
        &self.rows[r * n..(r + 1) * n]
    }
}

impl Workspace {
    /// Back to the empty active set: J = J₀.
    fn reset(&mut self, data: &PartData) {
        self.j.copy_from_slice(&data.j0);
        for &r in &self.active[..self.n_active] {
            self.is_active[r] = false;
        }
        self.n_active = 0;
        self.factor_valid = true;
        self.updates = 0;
    }

    /// Rebuilds J and R for the current active set from J₀, adding the rows
    /// again one by one: the rounding of many Givens updates is bounded by
    /// doing this every [`ActiveSetSettings::refresh_interval`] updates.
    fn rebuild(&mut self, data: &PartData, dependency_tol: f64) {
        let n = data.vars.len();
        let k = self.n_active;
        self.rebuild_rows[..k].copy_from_slice(&self.active[..k]);
        self.reset(data);
        for i in 0..k {
            let row = self.rebuild_rows[i];
            let a = data.row(n, row);
            for c in 0..n {
                self.d[c] = -dot(&self.j[c * n..(c + 1) * n], a);
            }
            let kk = self.n_active;
            let free: f64 = self.d[kk..].iter().map(|v| v * v).sum();
            let all: f64 = free + self.d[..kk].iter().map(|v| v * v).sum::<f64>();
            // Rows were independent when they entered; one that is not now
            // (rounding) is left out and re-enters through the iteration if
            // it is violated.
            if free > dependency_tol.powi(2) * all && all > 0.0 {
                self.add_row(n, row, 0.0);
            }
        }
    }

    /// Writes the part's x into the global θ.
    fn scatter(&self, data: &PartData, theta: &mut [f64]) {
        for (&v, &x) in data.vars.iter().zip(&self.x) {
            theta[v] = x;
        }
    }

    /// Makes (x, u) the minimiser on the current active set taken as
    /// equalities, dropping rows whose multiplier comes out negative until all
    /// are ≥ 0: a valid starting pair for the dual iteration. With an empty
    /// active set, x is the unconstrained minimiser.
    fn establish_warm_point(&mut self, data: &PartData, rhs: &dyn ConstraintRhs) {
        let n = data.vars.len();
        loop {
            let k = self.n_active;
            self.x.copy_from_slice(&self.x_unconstrained);
            if k == 0 {
                return;
            }
            // With x = x₀ + J₁ w: Nᵀ J₁ = Rᵀ, so Rᵀ w = b − Nᵀ x₀ and R u = w.
            for i in 0..k {
                let row = self.active[i];
                let a = data.row(n, row);
                self.tmp[i] = dot(a, &self.x_unconstrained) - rhs.value(data.row_global[row]);
            }
            for i in 0..k {
                let col = &self.r[i * n..i * n + i + 1];
                let s = self.tmp[i] - dot(&col[..i], &self.tmp[..i]);
                self.tmp[i] = s / col[i];
            }
            self.u[..k].copy_from_slice(&self.tmp[..k]);
            for c in (0..k).rev() {
                self.u[c] /= self.r[at(n, c, c)];
                let uc = self.u[c];
                for i in 0..c {
                    self.u[i] -= self.r[at(n, i, c)] * uc;
                }
            }
            let (worst, worst_u) =
                self.u[..k]
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |acc, (i, &v)| if v < acc.1 { (i, v) } else { acc },
                    );
            if worst_u < 0.0 {
                self.drop_row(n, worst);
                continue;
            }
            for c in 0..k {
                let w = self.tmp[c];
                for (xi, jv) in self.x.iter_mut().zip(&self.j[c * n..(c + 1) * n]) {
                    *xi += w * jv;
                }
            }
            return;
        }
    }

    /// The inactive row with the largest violation `Ω_r θ − ω_r` above `tol`.
    pub fn most_violated(
        &mut self,
        data: &PartData,
        rhs: &dyn ConstraintRhs,
        theta: &[f64],
        local_row: &[u32],
        tol: f64,
    ) -> Option<Candidate> {
        let n = data.vars.len();
        let mut best: Option<Candidate> = None;
        let mut best_violation = tol;
        rhs.most_violated_in(&data.group_global, theta, &mut self.found);
        for (g, group) in data.groups.iter().enumerate() {
            match self.found[g] {
                None => {}
                // The group's largest violation is within the tolerance:
                // nothing to add from it (its top row may well be active).
                Some((_, v)) if v <= tol => continue,
                Some((row, _)) => {
                    // A structured answer is re-evaluated on the stored row so
                    // that every candidate is compared on the same arithmetic.
                    // It is trusted only when it names an inactive row of the
                    // group; otherwise (an active row reported violated, by
                    // rounding) the group is scanned.
                    let local = local_row.get(row).map(|&l| l as usize).filter(|&l| {
                        l >= group.start && l < group.end && data.row_global[l] == row
                    });
                    if let Some(local) = local {
                        if !self.is_active[local] {
                            let omega = rhs.value(row);
                            let v = dot(data.row(n, local), &self.x) - omega;
                            if v > best_violation {
                                best_violation = v;
                                best = Some(Candidate { row: local, omega });
                            } else if v.is_nan() {
                                return Some(Candidate { row: local, omega });
                            }
                            continue;
                        }
                    }
                }
            }
            if !self.omega_cached[g] {
                let omega = &mut self.omega[group.start..group.end];
                match group.global_stride {
                    Some((first, stride)) => rhs.values_strided(first, stride, omega),
                    None => rhs.values(&data.row_global[group.start..group.end], omega),
                }
                self.omega_cached[g] = true;
            }
            if let Some(tail) = group.tail.as_ref().filter(|_| self.found[g].is_none()) {
                match self.scan_with_tail(data, group, tail, &mut best, &mut best_violation) {
                    Ok(()) => continue,
                    Err(nan) => return Some(nan),
                }
            }
            let range = group.start..group.end;
            if range.len() < SMALL_GROUP {
                // A few rows: one dot product each beats a column sweep's
                // loop overhead.
                for r in range {
                    if self.is_active[r] {
                        continue;
                    }
                    let v = dot(data.row(n, r), &self.x) - self.omega[r];
                    if v > best_violation {
                        best_violation = v;
                        best = Some(Candidate {
                            row: r,
                            omega: self.omega[r],
                        });
                    } else if v.is_nan() {
                        return Some(Candidate {
                            row: r,
                            omega: self.omega[r],
                        });
                    }
                }
                continue;
            }
            let n_rows = data.row_global.len();
            let v = &mut self.violation[range.clone()];
            for (vi, w) in v.iter_mut().zip(&self.omega[range.clone()]) {
                *vi = -w;
            }
            for (c, &xc) in self.x.iter().enumerate() {
                let col = &data.cols[c * n_rows + range.start..c * n_rows + range.end];
                dense::axpy(xc, col, v);
            }
            for (k, &vk) in v.iter().enumerate() {
                let r = range.start + k;
                if vk > best_violation && !self.is_active[r] {
                    best_violation = vk;
                    best = Some(Candidate {
                        row: r,
                        omega: self.omega[r],
                    });
                } else if vk.is_nan() {
                    // A NaN ω must not pass as satisfied: taking the row makes
                    // the step NaN, reported as a numerical failure.
                    return Some(Candidate {
                        row: r,
                        omega: self.omega[r],
                    });
                }
            }
        }
        best
    }

    /// The scan of `group` (ω cached) through its quadratic `tail`: rows
    /// before the tail by their dot products, the tail's by its polynomial,
    /// the row it names checked exactly, and the whole tail scanned exactly
    /// when the polynomial cannot decide. Updates `best` as the scan in
    /// [`Workspace::most_violated`] does; `Err` is a row with a NaN
    /// violation.
    fn scan_with_tail(
        &mut self,
        data: &PartData,
        group: &LocalGroup,
        tail: &QuadraticTail,
        best: &mut Option<Candidate>,
        best_violation: &mut f64,
    ) -> Result<(), Candidate> {
        let n = data.vars.len();
        let rows = tail.first..group.end;
        // Branch-free over the tail so that it vectorises: the estimated
        // violations (−∞ for active rows), their largest value by lanes, and
        // whether any is NaN.
        {
            let c = &tail.coefficients;
            let (fa, d1, d2) = (
                dot(&c[..n], &self.x),
                dot(&c[n..2 * n], &self.x),
                dot(&c[2 * n..], &self.x),
            );
            let v = &mut self.violation[rows.clone()];
            let inputs = self.omega[rows.clone()]
                .iter()
                .zip(&self.is_active[rows.clone()])
                .zip(tail.linear.iter().zip(&tail.quadratic));
            for (vi, ((&w, &active), (&s, &q))) in v.iter_mut().zip(inputs) {
                let e = fa + d1 * s + d2 * q - w;
                *vi = if active { f64::NEG_INFINITY } else { e };
            }
        }
        let v = &self.violation[rows.clone()];
        let mut lanes = [f64::NEG_INFINITY; 4];
        let mut nan = [false; 4];
        let mut blocks = v.chunks_exact(4);
        for block in &mut blocks {
            for k in 0..4 {
                lanes[k] = if block[k] > lanes[k] {
                    block[k]
                } else {
                    lanes[k]
                };
                nan[k] |= block[k].is_nan();
            }
        }
        let mut top = lanes.iter().fold(f64::NEG_INFINITY, |m, &l| m.max(l));
        let mut any_nan = nan.iter().any(|&b| b);
        for &e in blocks.remainder() {
            top = top.max(e);
            any_nan |= e.is_nan();
        }
        let exact = |r: usize, best: &mut Option<Candidate>, best_violation: &mut f64| {
            let v = dot(data.row(n, r), &self.x) - self.omega[r];
            let cand = Candidate {
                row: r,
                omega: self.omega[r],
            };
            if v > *best_violation {
                *best_violation = v;
                *best = Some(cand);
            } else if v.is_nan() {
                return Err(cand);
            }
            Ok(())
        };
        for r in group.start..tail.first {
            if !self.is_active[r] {
                exact(r, best, best_violation)?;
            }
        }
        if any_nan {
            let p = v.iter().position(|e| e.is_nan()).unwrap_or(0);
            return Err(Candidate {
                row: tail.first + p,
                omega: self.omega[tail.first + p],
            });
        }
        let x_max = self.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let margin = tail.deviation * x_max;
        if top + margin <= *best_violation {
            // No row of the tail can beat the best so far, nor the tolerance
            // (a NaN margin falls through to the exact scan).
            return Ok(());
        }
        let top_row = tail.first + v.iter().position(|&e| e == top).unwrap_or(0);
        let before = *best_violation;
        exact(top_row, best, best_violation)?;
        if *best_violation > before {
            // The named row beats the best so far (any other row of the
            // tail is within 2·margin of it): a violated row to add.
            return Ok(());
        }
        // The polynomial said a row might beat the best so far and the row
        // it named does not: decide on the rows themselves.
        for r in rows {
            if !self.is_active[r] {
                exact(r, best, best_violation)?;
            }
        }
        Ok(())
    }

    /// `r = R⁻¹ d₁` on the leading active square.
    fn solve_dual_step(&mut self, n: usize) {
        let k = self.n_active;
        self.dual_step[..k].copy_from_slice(&self.d[..k]);
        for c in (0..k).rev() {
            self.dual_step[c] /= self.r[at(n, c, c)];
            let rc = self.dual_step[c];
            for i in 0..c {
                self.dual_step[i] -= self.r[at(n, i, c)] * rc;
            }
        }
    }

    /// `z = J₂ d₂`, the primal step direction.
    fn primal_direction(&mut self, n: usize) {
        self.z.fill(0.0);
        for c in self.n_active..n {
            let dc = self.d[c];
            for (zi, jv) in self.z.iter_mut().zip(&self.j[c * n..(c + 1) * n]) {
                *zi += dc * jv;
            }
        }
    }

    /// Appends local row `row` (whose d is current) to the active set with
    /// multiplier `u`: rotates d₂ onto its first entry (rotating J alike) and
    /// appends d₁ as R's new column.
    fn add_row(&mut self, n: usize, row: usize, u: f64) {
        let k = self.n_active;
        for c in (k + 1..n).rev() {
            if let Some(g) = Givens::zeroing(self.d[c - 1], self.d[c]) {
                self.d[c - 1] = g.h;
                self.d[c] = 0.0;
                let (left, right) = column_pair(&mut self.j, n, c - 1);
                g.rotate(left, right);
            }
        }
        self.r[k * n..k * n + k + 1].copy_from_slice(&self.d[..=k]);
        self.active[k] = row;
        self.is_active[row] = true;
        self.u[k] = u;
        self.n_active = k + 1;
        self.updates += n - k;
    }

    /// Removes the active row at factor position `l`: shifts R's columns left
    /// and restores the triangle with rotations of neighbouring rows (J's
    /// columns rotated alike).
    fn drop_row(&mut self, n: usize, l: usize) {
        let k = self.n_active;
        self.is_active[self.active[l]] = false;
        for c in l..k - 1 {
            // Column c+1 has entries in rows 0..=c+1.
            self.r.copy_within((c + 1) * n..(c + 1) * n + c + 2, c * n);
            self.active[c] = self.active[c + 1];
            self.u[c] = self.u[c + 1];
        }
        let k = k - 1;
        self.n_active = k;
        self.updates += k - l;
        for c in l..k {
            let Some(g) = Givens::zeroing(self.r[at(n, c, c)], self.r[at(n, c + 1, c)]) else {
                continue;
            };
            self.r[at(n, c, c)] = g.h;
            self.r[at(n, c + 1, c)] = 0.0;
            for col in c + 1..k {
                let (a, b) = (self.r[at(n, c, col)], self.r[at(n, c + 1, col)]);
                self.r[at(n, c, col)] = g.c * a + g.s * b;
                self.r[at(n, c + 1, col)] = -g.s * a + g.c * b;
            }
            let (left, right) = column_pair(&mut self.j, n, c);
            g.rotate(left, right);
        }
    }
}
