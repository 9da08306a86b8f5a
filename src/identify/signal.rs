//! Signal processing for identification: a zero-phase low-pass
//! (Butterworth, run forward and backward), central differences for q̇ and
//! q̈, and the number of edge samples the filter disturbs.
//!
//! The filter is a cascade of second-order sections from the bilinear
//! transform with the cut-off pre-warped, so its −3 dB point is exactly the
//! requested one; run forward then backward its phase cancels and its
//! magnitude squares.

use std::f64::consts::PI;

/// A digital Butterworth low-pass as second-order sections.
#[derive(Clone, Debug, PartialEq)]
pub struct Butterworth {
    /// Per section `[b0, b1, b2, a1, a2]` (a0 = 1).
    sections: Vec<[f64; 5]>,
    cutoff: f64,
    rate: f64,
}

impl Butterworth {
    /// A low-pass of even `order` (2, 4, 6, 8) with its −3 dB point at
    /// `cutoff` Hz for samples at `rate` Hz. The cut-off must be positive
    /// and below the Nyquist frequency.
    pub fn low_pass(order: usize, cutoff: f64, rate: f64) -> Result<Self, String> {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(format!("sample rate {rate} Hz is not a positive number"));
        }
        if !(cutoff.is_finite() && cutoff > 0.0 && cutoff < 0.5 * rate) {
            return Err(format!(
                "cut-off {cutoff} Hz must be positive and below half the sample rate ({} Hz)",
                0.5 * rate
            ));
        }
        if order == 0 || order % 2 != 0 || order > 8 {
            return Err(format!("filter order {order}: 2, 4, 6 or 8 are supported"));
        }
        let k = (PI * cutoff / rate).tan();
        let sections = (0..order / 2)
            .map(|i| {
                // Pole pair i of the analog prototype: 1/Q = 2 sin((2i+1)π/2N).
                let inv_q = 2.0 * ((2 * i + 1) as f64 * PI / (2 * order) as f64).sin();
                let norm = 1.0 / (1.0 + k * inv_q + k * k);
                let b0 = k * k * norm;
                [
                    b0,
                    2.0 * b0,
                    b0,
                    2.0 * (k * k - 1.0) * norm,
                    (1.0 - k * inv_q + k * k) * norm,
                ]
            })
            .collect();
        Ok(Butterworth {
            sections,
            cutoff,
            rate,
        })
    }

    /// The cut-off [Hz].
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Samples at each end that the filter's start-up disturbs: the
    /// impulse response has decayed to well below 1e-3 after about 3/f_c
    /// seconds for orders up to 8.
    pub fn edge_samples(&self) -> usize {
        (3.0 * self.rate / self.cutoff).ceil() as usize
    }

    /// One pass through the sections, each started at rest on `x[0]`
    /// (transposed direct form II).
    fn pass(&self, x: &mut [f64]) {
        let Some(&level) = x.first() else { return };
        for s in &self.sections {
            let [b0, b1, b2, a1, a2] = *s;
            // The state of a section that has seen `level` for ever (its DC
            // gain is 1, so it outputs `level`).
            let mut z2 = (b2 - a2) * level;
            let mut z1 = (b1 - a1) * level + z2;
            for v in x.iter_mut() {
                let input = *v;
                let y = b0 * input + z1;
                z1 = b1 * input - a1 * y + z2;
                z2 = b2 * input - a2 * y;
                *v = y;
            }
        }
    }

    /// Zero-phase filtering: forward and backward over `x` extended at both
    /// ends by its odd reflection (as scipy's `filtfilt` does), so that a
    /// ramp or a constant passes unchanged and the edges start smoothly.
    pub fn filtfilt(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        // Twice the edge: the start-up of each pass has decayed (to ~1e-6) by
        // the time it reaches the data.
        let pad = (2 * self.edge_samples()).min(n - 1);
        let mut ext = Vec::with_capacity(n + 2 * pad);
        ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        self.pass(&mut ext);
        ext.reverse();
        self.pass(&mut ext);
        ext.reverse();
        ext[pad..pad + n].to_vec()
    }

    /// [`Self::filtfilt`] on a strided signal in place: samples
    /// `data[offset], data[offset + stride], …` (`len` of them).
    pub fn filtfilt_strided(&self, data: &mut [f64], offset: usize, stride: usize, len: usize) {
        let x: Vec<f64> = (0..len).map(|k| data[offset + k * stride]).collect();
        for (k, v) in self.filtfilt(&x).into_iter().enumerate() {
            data[offset + k * stride] = v;
        }
    }
}

/// First and second central differences of `x` sampled every `h` s:
/// `(x[k+1] − x[k−1]) / 2h` and `(x[k+1] − 2x[k] + x[k−1]) / h²`, the end
/// samples copied from their neighbours (they fall in the trimmed edges).
pub fn central_differences(x: &[f64], h: f64) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut d = vec![0.0; n];
    let mut dd = vec![0.0; n];
    if n < 3 {
        return (d, dd);
    }
    for k in 1..n - 1 {
        d[k] = (x[k + 1] - x[k - 1]) / (2.0 * h);
        dd[k] = (x[k + 1] - 2.0 * x[k] + x[k - 1]) / (h * h);
    }
    d[0] = d[1];
    d[n - 1] = d[n - 2];
    dd[0] = dd[1];
    dd[n - 1] = dd[n - 2];
    (d, dd)
}
