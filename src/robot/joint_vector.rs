//! Joint-space vectors and matrices for an arm of n ≤ [`MAX_JOINTS`] joints,
//! sized at run time but stored inline.
//!
//! Why not `DVector`/`DMatrix`: the control loop passes joint vectors by
//! value sample after sample (errors, inputs, torques, records), and a heap
//! vector would allocate at every copy. Why not const generics: the
//! augmented model needs `3·N` as a type, which stable Rust cannot express,
//! and monomorphising the whole pipeline for every n would compile it twelve
//! times. A fixed-capacity vector is `Copy`, allocation-free, and costs the
//! six-joint PUMA 560 nothing it can measure: the flops are the same, only
//! the loop bounds are read at run time.
//!
//! [`BoundedVector`] keeps the entries past its length at zero, so derived
//! comparisons and hashes of the storage agree with those of the slice.

use std::fmt;
use std::ops::{Add, AddAssign, Deref, DerefMut, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use nalgebra::{Matrix6, Vector6};

use super::chain::MAX_JOINTS;

/// A vector of at most `CAP` entries stored inline; it derefs to the slice
/// of its `len()` entries.
#[derive(Clone, Copy)]
pub struct BoundedVector<const CAP: usize> {
    len: usize,
    data: [f64; CAP],
}

/// A joint-space vector (q, q̇, τ, e, u, …) of an arm of n ≤ 12 joints.
pub type JointVector = BoundedVector<MAX_JOINTS>;

impl<const CAP: usize> BoundedVector<CAP> {
    /// The most entries this type holds.
    pub const CAPACITY: usize = CAP;

    /// `n` zeros.
    ///
    /// # Panics
    /// If `n > CAP` (callers size vectors from a validated arm).
    pub fn zeros(n: usize) -> Self {
        assert!(
            n <= CAP,
            "a vector of {n} entries exceeds the capacity {CAP}"
        );
        Self {
            len: n,
            data: [0.0; CAP],
        }
    }

    /// `n` copies of `v`.
    pub fn repeat(n: usize, v: f64) -> Self {
        let mut out = Self::zeros(n);
        out.fill(v);
        out
    }

    /// A copy of `s`.
    ///
    /// # Panics
    /// If `s` is longer than `CAP`.
    pub fn from_slice(s: &[f64]) -> Self {
        let mut out = Self::zeros(s.len());
        out.copy_from_slice(s);
        out
    }

    /// `[f(0), …, f(n−1)]`.
    pub fn from_fn(n: usize, mut f: impl FnMut(usize) -> f64) -> Self {
        let mut out = Self::zeros(n);
        for (j, v) in out.iter_mut().enumerate() {
            *v = f(j);
        }
        out
    }

    /// `s` as a vector, or `None` if it is longer than `CAP`.
    pub fn try_from_slice(s: &[f64]) -> Option<Self> {
        (s.len() <= CAP).then(|| Self::from_slice(s))
    }

    /// The entries.
    #[inline]
    pub fn as_slice(&self) -> &[f64] {
        &self.data[..self.len]
    }

    /// The whole storage, past the length too (zero there). A hook for the
    /// tests, outside the crate in tests/ (so that `cargo test` compiles
    /// the library once): not part of the API.
    #[doc(hidden)]
    pub fn storage(&self) -> &[f64; CAP] {
        &self.data
    }

    /// The entries, mutably.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data[..self.len]
    }

    /// Entry-wise `f(self[j], other[j])`.
    ///
    /// # Panics
    /// If the lengths differ.
    #[inline]
    pub fn zip_map(&self, other: &Self, mut f: impl FnMut(f64, f64) -> f64) -> Self {
        assert_eq!(self.len, other.len, "joint vectors of different lengths");
        let mut out = Self::zeros(self.len);
        for j in 0..self.len {
            out.data[j] = f(self.data[j], other.data[j]);
        }
        out
    }

    /// Entry-wise `f(self[j])`.
    #[inline]
    pub fn map(&self, mut f: impl FnMut(f64) -> f64) -> Self {
        let mut out = Self::zeros(self.len);
        for j in 0..self.len {
            out.data[j] = f(self.data[j]);
        }
        out
    }

    /// The Euclidean norm.
    pub fn norm(&self) -> f64 {
        self.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// The largest magnitude (0 for an empty vector).
    pub fn amax(&self) -> f64 {
        self.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.iter().all(|v| v.is_finite())
    }

    /// The inner product.
    ///
    /// # Panics
    /// If the lengths differ.
    pub fn dot(&self, other: &Self) -> f64 {
        assert_eq!(self.len, other.len, "joint vectors of different lengths");
        self.iter().zip(other.iter()).map(|(a, b)| a * b).sum()
    }

    /// The entries as a `Vector6` (six-entry vectors only: for code that
    /// works in nalgebra's fixed-size types on a six-joint arm).
    ///
    /// # Panics
    /// If the length is not 6.
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::from_column_slice(self.as_slice())
    }
}

impl<const CAP: usize> Default for BoundedVector<CAP> {
    fn default() -> Self {
        Self::zeros(0)
    }
}

impl<const CAP: usize> Deref for BoundedVector<CAP> {
    type Target = [f64];
    #[inline]
    fn deref(&self) -> &[f64] {
        self.as_slice()
    }
}

impl<const CAP: usize> DerefMut for BoundedVector<CAP> {
    #[inline]
    fn deref_mut(&mut self) -> &mut [f64] {
        self.as_mut_slice()
    }
}

impl<'a, const CAP: usize> IntoIterator for &'a BoundedVector<CAP> {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

impl<const CAP: usize> PartialEq for BoundedVector<CAP> {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl<const CAP: usize> fmt::Debug for BoundedVector<CAP> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<const CAP: usize> From<Vector6<f64>> for BoundedVector<CAP> {
    fn from(v: Vector6<f64>) -> Self {
        Self::from_slice(v.as_slice())
    }
}

impl<const CAP: usize> From<&Vector6<f64>> for BoundedVector<CAP> {
    fn from(v: &Vector6<f64>) -> Self {
        Self::from_slice(v.as_slice())
    }
}

impl<const N: usize, const CAP: usize> From<[f64; N]> for BoundedVector<CAP> {
    fn from(v: [f64; N]) -> Self {
        Self::from_slice(&v)
    }
}

impl<const CAP: usize> From<&[f64]> for BoundedVector<CAP> {
    fn from(v: &[f64]) -> Self {
        Self::from_slice(v)
    }
}

macro_rules! entrywise {
    ($tr:ident, $f:ident, $op:tt, $atr:ident, $af:ident) => {
        impl<const CAP: usize> $tr for BoundedVector<CAP> {
            type Output = Self;
            #[inline]
            fn $f(self, rhs: Self) -> Self {
                self.zip_map(&rhs, |a, b| a $op b)
            }
        }
        impl<const CAP: usize> $tr<&BoundedVector<CAP>> for &BoundedVector<CAP> {
            type Output = BoundedVector<CAP>;
            #[inline]
            fn $f(self, rhs: &BoundedVector<CAP>) -> BoundedVector<CAP> {
                self.zip_map(rhs, |a, b| a $op b)
            }
        }
        impl<const CAP: usize> $tr<&BoundedVector<CAP>> for BoundedVector<CAP> {
            type Output = BoundedVector<CAP>;
            #[inline]
            fn $f(self, rhs: &BoundedVector<CAP>) -> BoundedVector<CAP> {
                self.zip_map(rhs, |a, b| a $op b)
            }
        }
        impl<const CAP: usize> $tr<BoundedVector<CAP>> for &BoundedVector<CAP> {
            type Output = BoundedVector<CAP>;
            #[inline]
            fn $f(self, rhs: BoundedVector<CAP>) -> BoundedVector<CAP> {
                self.zip_map(&rhs, |a, b| a $op b)
            }
        }
        impl<const CAP: usize> $atr for BoundedVector<CAP> {
            #[inline]
            fn $af(&mut self, rhs: Self) {
                *self = self.zip_map(&rhs, |a, b| a $op b);
            }
        }
        impl<const CAP: usize> $atr<&BoundedVector<CAP>> for BoundedVector<CAP> {
            #[inline]
            fn $af(&mut self, rhs: &BoundedVector<CAP>) {
                *self = self.zip_map(rhs, |a, b| a $op b);
            }
        }
    };
}
entrywise!(Add, add, +, AddAssign, add_assign);
entrywise!(Sub, sub, -, SubAssign, sub_assign);

impl<const CAP: usize> Mul<f64> for BoundedVector<CAP> {
    type Output = Self;
    #[inline]
    fn mul(self, s: f64) -> Self {
        self.map(|a| a * s)
    }
}

impl<const CAP: usize> Mul<f64> for &BoundedVector<CAP> {
    type Output = BoundedVector<CAP>;
    #[inline]
    fn mul(self, s: f64) -> BoundedVector<CAP> {
        self.map(|a| a * s)
    }
}

impl<const CAP: usize> MulAssign<f64> for BoundedVector<CAP> {
    #[inline]
    fn mul_assign(&mut self, s: f64) {
        for v in self.iter_mut() {
            *v *= s;
        }
    }
}

impl<const CAP: usize> Div<f64> for BoundedVector<CAP> {
    type Output = Self;
    #[inline]
    fn div(self, s: f64) -> Self {
        self.map(|a| a / s)
    }
}

impl<const CAP: usize> Neg for BoundedVector<CAP> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl<const CAP: usize> serde::Serialize for BoundedVector<CAP> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

/// A list of numbers, or one number (a one-entry vector: the configuration
/// repeats it for every joint).
impl<'de, const CAP: usize> serde::Deserialize<'de> for BoundedVector<CAP> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Given {
            One(f64),
            List(Vec<f64>),
        }
        let v = match Given::deserialize(d).map_err(|_| {
            serde::de::Error::custom("expected a number or a list of numbers (one per joint)")
        })? {
            Given::One(x) => vec![x],
            Given::List(v) => v,
        };
        Self::try_from_slice(&v).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "{} values given, at most {CAP} (one per joint) are allowed",
                v.len()
            ))
        })
    }
}

/// A square joint-space matrix (M(q), gains) of an arm of n ≤ 12 joints,
/// stored inline in row-major order.
#[derive(Clone, Copy)]
pub struct JointMatrix {
    n: usize,
    data: [f64; MAX_JOINTS * MAX_JOINTS],
}

impl JointMatrix {
    /// The n × n zero matrix.
    pub fn zeros(n: usize) -> Self {
        assert!(n <= MAX_JOINTS, "a {n} × {n} matrix exceeds the capacity");
        Self {
            n,
            data: [0.0; MAX_JOINTS * MAX_JOINTS],
        }
    }

    /// The n × n identity.
    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n);
        for j in 0..n {
            m[(j, j)] = 1.0;
        }
        m
    }

    /// n.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The n² entries, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.data[..self.n * self.n]
    }

    /// The n² entries, row-major, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.data[..self.n * self.n]
    }

    /// `M v`.
    pub fn mul_vec(&self, v: &JointVector) -> JointVector {
        assert_eq!(v.len(), self.n, "matrix and vector sizes disagree");
        let mut out = JointVector::zeros(self.n);
        for (r, o) in out.iter_mut().enumerate() {
            let row = &self.data[r * self.n..(r + 1) * self.n];
            *o = row.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
        }
        out
    }

    /// `M⁻¹ b` for a symmetric positive definite M (Cholesky), or non-finite
    /// entries if M is not.
    pub fn solve_spd(&self, b: &JointVector) -> JointVector {
        let mut m = *self;
        let mut x = *b;
        super::chain::kernels::solve_spd_in_place(m.as_mut_slice(), self.n, x.as_mut_slice());
        x
    }

    /// A six-joint matrix as a `Matrix6`.
    ///
    /// # Panics
    /// If n is not 6.
    pub fn to_matrix6(&self) -> Matrix6<f64> {
        assert_eq!(self.n, 6, "a {0} × {0} matrix is not 6 × 6", self.n);
        Matrix6::from_fn(|r, c| self[(r, c)])
    }
}

impl From<Matrix6<f64>> for JointMatrix {
    fn from(m: Matrix6<f64>) -> Self {
        let mut out = Self::zeros(6);
        for r in 0..6 {
            for c in 0..6 {
                out[(r, c)] = m[(r, c)];
            }
        }
        out
    }
}

impl Mul<JointVector> for JointMatrix {
    type Output = JointVector;
    fn mul(self, v: JointVector) -> JointVector {
        self.mul_vec(&v)
    }
}

impl Mul<&JointVector> for &JointMatrix {
    type Output = JointVector;
    fn mul(self, v: &JointVector) -> JointVector {
        self.mul_vec(v)
    }
}

impl Mul<JointVector> for &JointMatrix {
    type Output = JointVector;
    fn mul(self, v: JointVector) -> JointVector {
        self.mul_vec(&v)
    }
}

impl Mul<&JointVector> for JointMatrix {
    type Output = JointVector;
    fn mul(self, v: &JointVector) -> JointVector {
        self.mul_vec(v)
    }
}

impl std::ops::Index<(usize, usize)> for JointMatrix {
    type Output = f64;
    #[inline]
    fn index(&self, (r, c): (usize, usize)) -> &f64 {
        debug_assert!(r < self.n && c < self.n);
        &self.data[r * self.n + c]
    }
}

impl std::ops::IndexMut<(usize, usize)> for JointMatrix {
    #[inline]
    fn index_mut(&mut self, (r, c): (usize, usize)) -> &mut f64 {
        debug_assert!(r < self.n && c < self.n);
        &mut self.data[r * self.n + c]
    }
}

impl PartialEq for JointMatrix {
    fn eq(&self, other: &Self) -> bool {
        self.n == other.n && self.as_slice() == other.as_slice()
    }
}

impl fmt::Debug for JointMatrix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let rows: Vec<&[f64]> = self.as_slice().chunks(self.n.max(1)).collect();
        f.debug_list().entries(rows).finish()
    }
}
