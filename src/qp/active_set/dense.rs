//! Small dense kernels on column-major slices: Cholesky, the inverse factor,
//! triangular products and Givens rotations.
//!
//! The components this solver works on have a handful of variables (6–7 for
//! the per-joint MPC QPs, 36 coupled), where loop overhead, not flops,
//! dominates; plain loops over contiguous columns beat a general library
//! call here (see the `kernels` group of `benches/qp.rs`).

/// Element (row, col) of a column-major matrix with leading dimension `ld`.
#[inline(always)]
pub fn at(ld: usize, row: usize, col: usize) -> usize {
    col * ld + row
}

/// `Σ a_i b_i`, with four partial sums: a single running sum is bound by
/// the add latency (4 cycles per entry), four keep the pipeline full.
#[inline(always)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ac, ar) = a.split_at(n - n % 4);
    let (bc, br) = b.split_at(n - n % 4);
    for (x, y) in ac.chunks_exact(4).zip(bc.chunks_exact(4)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ar.iter().zip(br) {
        s += x * y;
    }
    s
}

/// `y += α x`.
#[inline(always)]
pub(super) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Cholesky factor in place: on entry the lower triangle of the symmetric
/// `a` (n × n, column-major), on exit L with `A = L Lᵀ` in the lower triangle.
/// `None` when a pivot is not positive relative to its diagonal entry (the
/// matrix is not numerically positive definite).
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> Option<()> {
    for j in 0..n {
        let diag = a[at(n, j, j)];
        let mut s = diag;
        for k in 0..j {
            let l = a[at(n, j, k)];
            s -= l * l;
        }
        // A pivot that lost all but ~1e-14 of its diagonal means P is
        // singular to working precision: the dual iteration would divide by it.
        if s.is_nan() || s <= 1e-14 * diag.abs() || !s.is_finite() {
            return None;
        }
        let ljj = s.sqrt();
        a[at(n, j, j)] = ljj;
        for i in j + 1..n {
            let mut s = a[at(n, i, j)];
            for k in 0..j {
                s -= a[at(n, i, k)] * a[at(n, j, k)];
            }
            a[at(n, i, j)] = s / ljj;
        }
    }
    Some(())
}

/// `J₀ = L⁻ᵀ` (upper triangular, column-major) from the Cholesky factor L.
pub fn inverse_transposed_factor(l: &[f64], n: usize) -> Vec<f64> {
    // Columns of X = L⁻¹ by forward substitution, X lower triangular.
    let mut x = vec![0.0; n * n];
    for c in 0..n {
        x[at(n, c, c)] = 1.0 / l[at(n, c, c)];
        for i in c + 1..n {
            let mut s = 0.0;
            for k in c..i {
                s += l[at(n, i, k)] * x[at(n, k, c)];
            }
            x[at(n, i, c)] = -s / l[at(n, i, i)];
        }
    }
    let mut j0 = vec![0.0; n * n];
    for c in 0..n {
        for r in 0..=c {
            j0[at(n, r, c)] = x[at(n, c, r)];
        }
    }
    j0
}

/// `x = −J₀ J₀ᵀ q = −P⁻¹ q` for upper-triangular J₀ (n × n); `tmp` has length n.
pub(super) fn unconstrained_minimiser(
    j0: &[f64],
    n: usize,
    q: &[f64],
    tmp: &mut [f64],
    x: &mut [f64],
) {
    // tmp = J₀ᵀ q: entry c is column c of J₀ (rows 0..=c) against q.
    for c in 0..n {
        tmp[c] = dot(&j0[c * n..c * n + c + 1], &q[..=c]);
    }
    x.fill(0.0);
    for c in 0..n {
        axpy(-tmp[c], &j0[c * n..c * n + c + 1], &mut x[..=c]);
    }
}

/// The non-zeros of an upper-triangular n × n matrix, column by column: for
/// a J₀ = L⁻ᵀ with few of them (a Hessian that is block diagonal in an
/// interleaved order, as a coupled predictive controller's per-joint
/// blocks are), the unconstrained minimiser touches only those.
#[derive(Clone, Debug)]
pub(super) struct SparseUpper {
    /// Column c's entries are `start[c]..start[c + 1]` of `rows`/`values`.
    start: Vec<usize>,
    rows: Vec<usize>,
    values: Vec<f64>,
}

impl SparseUpper {
    /// The non-zeros of the upper-triangular column-major `m` (n × n), or
    /// `None` when they are more than a third of its triangle (the dense
    /// kernel is then as fast).
    pub fn of(m: &[f64], n: usize) -> Option<SparseUpper> {
        let mut start = Vec::with_capacity(n + 1);
        let (mut rows, mut values) = (Vec::new(), Vec::new());
        start.push(0);
        for c in 0..n {
            for r in 0..=c {
                let v = m[c * n + r];
                if v != 0.0 {
                    rows.push(r);
                    values.push(v);
                }
            }
            start.push(rows.len());
        }
        (3 * rows.len() <= n * (n + 1) / 2).then_some(SparseUpper {
            start,
            rows,
            values,
        })
    }

    /// [`unconstrained_minimiser`] on these non-zeros: `x = −J₀ J₀ᵀ q`.
    pub fn unconstrained_minimiser(&self, q: &[f64], tmp: &mut [f64], x: &mut [f64]) {
        for (c, t) in tmp.iter_mut().enumerate() {
            let k = self.start[c]..self.start[c + 1];
            *t = self.rows[k.clone()]
                .iter()
                .zip(&self.values[k])
                .map(|(&r, &v)| v * q[r])
                .sum();
        }
        x.fill(0.0);
        for (c, &t) in tmp.iter().enumerate() {
            let k = self.start[c]..self.start[c + 1];
            for (&r, &v) in self.rows[k.clone()].iter().zip(&self.values[k]) {
                x[r] -= t * v;
            }
        }
    }
}

/// A Givens rotation `[c s; −s c]` taking (a, b) to (h, 0), with h = hypot(a, b).
#[derive(Clone, Copy, Debug)]
pub struct Givens {
    pub c: f64,
    pub s: f64,
    pub h: f64,
}

impl Givens {
    /// The rotation zeroing b against a; `None` when b is already zero.
    #[inline]
    pub fn zeroing(a: f64, b: f64) -> Option<Givens> {
        if b == 0.0 {
            return None;
        }
        let h = a.hypot(b);
        Some(Givens {
            c: a / h,
            s: b / h,
            h,
        })
    }

    /// Applies the rotation to the pair of columns (x, y): x ← c x + s y,
    /// y ← −s x + c y.
    #[inline]
    pub fn rotate(&self, x: &mut [f64], y: &mut [f64]) {
        for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
            let (a, b) = (*xi, *yi);
            *xi = self.c * a + self.s * b;
            *yi = -self.s * a + self.c * b;
        }
    }
}

/// Columns `k` and `k + 1` of a column-major matrix with leading dimension `ld`.
#[inline]
pub(super) fn column_pair(m: &mut [f64], ld: usize, k: usize) -> (&mut [f64], &mut [f64]) {
    let (left, right) = m[k * ld..(k + 2) * ld].split_at_mut(ld);
    (left, right)
}
