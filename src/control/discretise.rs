//! Zero-order-hold discretisation of continuous LTI models, and the discrete
//! tracking-error model (24) of the paper obtained with it.
//!
//! The discretisation is general: `exp([[A, B], [0, 0]]·h) = [[A_d, B_d], [0, I]]`
//! (Van Loan's block trick), with the matrix exponential by scaling and
//! squaring of the degree-13 Padé approximant (Higham 2005). Nothing here knows
//! that the tracking error is a double integrator; that is only the input.

use nalgebra::DMatrix;

use super::model::TrackingErrorModel;

/// Errors of the discretisation (bad model data).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DiscretiseError {
    /// The sampling period is not a positive finite number.
    #[error("sampling period h = {0} must be positive and finite")]
    BadPeriod(f64),
    /// A and B do not fit together.
    #[error("model dimensions disagree: {0}")]
    Dimension(String),
    /// A or B holds NaN or infinity.
    #[error("the continuous model holds a non-finite entry")]
    NonFinite,
}

/// Degree-13 Padé coefficients b_0..b_13 (Higham 2005, Table 10.4 of
/// "Functions of Matrices").
const PADE13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// ‖A‖₁ bound below which the degree-13 approximant is accurate to unit
/// roundoff without scaling (θ₁₃ of Higham 2005).
const THETA13: f64 = 5.371_920_351_148_152;

/// The matrix exponential e^A of a square matrix.
///
/// Scaling and squaring with the [13/13] Padé approximant: backward error of
/// the order of unit roundoff for any A (Higham 2005). A must be finite.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    assert_eq!(n, a.ncols(), "expm needs a square matrix");
    let norm1 = (0..n)
        .map(|j| a.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // s squarings bring ‖A/2^s‖₁ under θ₁₃.
    let s = if norm1 > THETA13 {
        (norm1 / THETA13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let id = DMatrix::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &PADE13;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &id * b[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &id * b[0];
    // (V − U) is well conditioned for ‖A‖₁ ≤ θ₁₃ (Higham), so LU is enough.
    let mut r = (&v - &u)
        .lu()
        .solve(&(&v + &u))
        .expect("V − U of the Padé approximant is nonsingular for ‖A‖₁ ≤ θ₁₃");
    for _ in 0..s {
        r = &r * &r;
    }
    r
}

/// Zero-order-hold discretisation of `ẋ = A x + B u` with period `h`:
/// returns `(A_d, B_d)` with `x(k+1) = A_d x(k) + B_d u(k)` for u held
/// constant over each period.
pub fn zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    h: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), DiscretiseError> {
    if !(h.is_finite() && h > 0.0) {
        return Err(DiscretiseError::BadPeriod(h));
    }
    let n = a.nrows();
    if a.ncols() != n || b.nrows() != n {
        return Err(DiscretiseError::Dimension(format!(
            "A is {}×{}, B is {}×{}",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols()
        )));
    }
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(DiscretiseError::NonFinite);
    }
    let m = b.ncols();
    let mut block = DMatrix::<f64>::zeros(n + m, n + m);
    block.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    block.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = expm(&block);
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// The continuous tracking-error dynamics (6) of the paper for n joints:
/// `d/dt [e; ė] = [[0, I], [0, 0]] [e; ė] + [0; I] u` (the disturbance w is
/// left out, as in (24)).
pub fn tracking_error_continuous(n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut b = DMatrix::<f64>::zeros(2 * n, n);
    for j in 0..n {
        a[(j, n + j)] = 1.0;
        b[(n + j, j)] = 1.0;
    }
    (a, b)
}

/// The discrete tracking-error model (24) of n joints, `x_d = [e; ė]`,
/// `y = e`, by ZOH of (6) at period `h`.
pub fn tracking_error_model(h: f64, n: usize) -> Result<TrackingErrorModel, DiscretiseError> {
    if n == 0 {
        return Err(DiscretiseError::Dimension("a model of 0 joints".into()));
    }
    let (a, b) = tracking_error_continuous(n);
    let (ad, bd) = zoh(&a, &b, h)?;
    let mut cd = DMatrix::<f64>::zeros(n, 2 * n);
    for j in 0..n {
        cd[(j, j)] = 1.0;
    }
    Ok(TrackingErrorModel {
        h,
        a: ad,
        b: bd,
        c: cd,
    })
}
