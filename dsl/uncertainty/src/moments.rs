//! Moments estimated from mode-labelled samples (Assumption 2 of the paper).
//!
//! Means are sample means, covariances have divisor `N_k - 1`, and each estimate keeps its `N_k`
//! for the robustification of Theorem 1. Estimation from stored samples is two-pass (mean,
//! then centred products), which stays accurate for face coefficients with offsets of about
//! 1e3, and allocates nothing per sample; [`MomentAccumulator`] estimates in one pass as the
//! samples are made (shifted sums, equally accurate), without storing them.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::error::UncertaintyError;
use super::gaussian::Gaussian;
use super::gmm::{check_weight, check_weight_sum, Gmm};

/// Samples of `delta` (rows of a matrix) with the mode each belongs to (labels `0..K`).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledSamples {
    samples: DMatrix<f64>,
    labels: Vec<usize>,
    n_modes: usize,
}

impl LabelledSamples {
    /// Samples as the rows of `samples` (`N x n`) and one label per row. The number of modes
    /// `K` is `max(label) + 1`; a label in `0..K` with fewer than 2 samples is an error when
    /// the moments are estimated.
    ///
    /// Errors: no samples, dimension 0, a label count that differs from the row count, a
    /// non-finite entry.
    pub fn new(samples: DMatrix<f64>, labels: Vec<usize>) -> Result<Self, UncertaintyError> {
        if samples.nrows() == 0 {
            return Err(UncertaintyError::Empty {
                what: "sample set".into(),
            });
        }
        if samples.ncols() == 0 {
            return Err(UncertaintyError::Empty {
                what: "sample dimension".into(),
            });
        }
        if labels.len() != samples.nrows() {
            return Err(UncertaintyError::DimensionMismatch {
                what: "number of labels vs number of samples".into(),
                expected: samples.nrows(),
                got: labels.len(),
            });
        }
        check_finite_rows(&samples)?;
        let n_modes = labels.iter().copied().max().map_or(0, |m| m + 1);
        Ok(Self {
            samples,
            labels,
            n_modes,
        })
    }

    /// As [`new`](Self::new), from one vector per sample.
    ///
    /// Errors: as [`new`](Self::new), and vectors of different lengths.
    pub fn from_vectors(
        samples: &[DVector<f64>],
        labels: Vec<usize>,
    ) -> Result<Self, UncertaintyError> {
        let dim = samples.first().map_or(0, |s| s.len());
        if let Some((i, s)) = samples.iter().enumerate().find(|(_, s)| s.len() != dim) {
            return Err(UncertaintyError::DimensionMismatch {
                what: format!("length of sample {i} vs sample 0"),
                expected: dim,
                got: s.len(),
            });
        }
        let m = DMatrix::from_fn(samples.len(), dim, |i, j| samples[i][j]);
        Self::new(m, labels)
    }

    /// The samples, one per row.
    pub fn samples(&self) -> &DMatrix<f64> {
        &self.samples
    }

    /// The mode label of each sample.
    pub fn labels(&self) -> &[usize] {
        &self.labels
    }

    /// Number of samples `N`.
    pub fn n_samples(&self) -> usize {
        self.samples.nrows()
    }

    /// Dimension `n` of each sample.
    pub fn dim(&self) -> usize {
        self.samples.ncols()
    }

    /// Number of modes `K = max(label) + 1`.
    pub fn n_modes(&self) -> usize {
        self.n_modes
    }

    /// Samples per mode, `N_k`.
    pub fn counts(&self) -> Vec<usize> {
        let mut counts = vec![0; self.n_modes];
        for &l in &self.labels {
            counts[l] += 1;
        }
        counts
    }

    /// Per-mode moments with weights `pi_k = N_k / N`.
    ///
    /// Errors: a mode with `N_k < 2` ([`UncertaintyError::TooFewSamples`] naming it).
    pub fn estimate(&self) -> Result<EstimatedGmm, UncertaintyError> {
        let n = self.n_samples() as f64;
        let weights: Vec<f64> = self.counts().iter().map(|&c| c as f64 / n).collect();
        self.estimate_modes(&weights)
    }

    /// Per-mode moments with given weights (one per mode label `0..K`, each in (0, 1], summing
    /// to 1 within [`WEIGHT_SUM_TOLERANCE`](super::gmm::WEIGHT_SUM_TOLERANCE)), as when the
    /// predictor reports the mode probabilities (Assumption 2).
    ///
    /// Errors: as [`estimate`](Self::estimate), a weight count other than `K`, a bad weight.
    pub fn estimate_with_weights(&self, weights: &[f64]) -> Result<EstimatedGmm, UncertaintyError> {
        if weights.len() != self.n_modes {
            return Err(UncertaintyError::DimensionMismatch {
                what: "number of weights vs number of modes (max label + 1)".into(),
                expected: self.n_modes,
                got: weights.len(),
            });
        }
        for (k, &w) in weights.iter().enumerate() {
            check_weight(Some(k), w)?;
        }
        check_weight_sum(weights.iter().copied())?;
        self.estimate_modes(weights)
    }

    /// All samples pooled into one mode, labels ignored: sample mean and covariance (divisor
    /// `N - 1`) of the whole set (unimodal modelling from raw samples).
    ///
    /// Errors: fewer than 2 samples.
    pub fn pooled(&self) -> Result<EstimatedMode, UncertaintyError> {
        EstimatedMode::from_rows(&self.samples)
    }

    fn estimate_modes(&self, weights: &[f64]) -> Result<EstimatedGmm, UncertaintyError> {
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); self.n_modes];
        for (i, &l) in self.labels.iter().enumerate() {
            members[l].push(i);
        }
        let modes = members
            .iter()
            .zip(weights)
            .enumerate()
            .map(|(k, (rows, &w))| {
                // Finiteness was checked when the samples were stored.
                let mode = estimate(rows.len(), self.dim(), Some(k), false, |i, buf| {
                    for (b, v) in buf.iter_mut().zip(self.samples.row(rows[i]).iter()) {
                        *b = *v;
                    }
                })?;
                Ok((w, mode))
            })
            .collect::<Result<Vec<_>, UncertaintyError>>()?;
        Ok(EstimatedGmm { modes })
    }
}

/// Moments of one mode estimated from its `n` samples: sample mean, sample covariance with
/// divisor `n - 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatedMode {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    n: usize,
}

impl EstimatedMode {
    /// From one vector per sample.
    ///
    /// ```
    /// use nalgebra::dvector;
    /// use riskcone_uncertainty::EstimatedMode;
    ///
    /// let m = EstimatedMode::from_samples(&[dvector![0.0, 1.0], dvector![2.0, 3.0]])?;
    /// assert_eq!(m.mean(), &dvector![1.0, 2.0]);
    /// assert_eq!(m.cov()[(0, 1)], 2.0); // divisor N - 1 = 1
    /// assert_eq!(m.n(), 2);
    /// # Ok::<(), riskcone_uncertainty::UncertaintyError>(())
    /// ```
    ///
    /// Errors: fewer than 2 samples, dimension 0, vectors of different lengths, a non-finite
    /// entry.
    pub fn from_samples(samples: &[DVector<f64>]) -> Result<Self, UncertaintyError> {
        let dim = samples.first().map_or(0, |s| s.len());
        if let Some((i, s)) = samples.iter().enumerate().find(|(_, s)| s.len() != dim) {
            return Err(UncertaintyError::DimensionMismatch {
                what: format!("length of sample {i} vs sample 0"),
                expected: dim,
                got: s.len(),
            });
        }
        estimate(samples.len(), dim, None, true, |i, buf| {
            buf.copy_from_slice(samples[i].as_slice())
        })
    }

    /// From the rows of `samples` (`N x n`).
    ///
    /// Errors: fewer than 2 rows, no columns, a non-finite entry.
    pub fn from_rows(samples: &DMatrix<f64>) -> Result<Self, UncertaintyError> {
        estimate(samples.nrows(), samples.ncols(), None, true, |i, buf| {
            for (b, v) in buf.iter_mut().zip(samples.row(i).iter()) {
                *b = *v;
            }
        })
    }

    /// From fixed-size arrays, e.g. `&[[f64; 3]]` of face coefficients.
    ///
    /// Errors: fewer than 2 samples, `D = 0`, a non-finite entry.
    pub fn from_arrays<const D: usize>(samples: &[[f64; D]]) -> Result<Self, UncertaintyError> {
        estimate(samples.len(), D, None, true, |i, buf| {
            buf.copy_from_slice(&samples[i])
        })
    }

    /// The sample mean `mu_hat`.
    pub fn mean(&self) -> &DVector<f64> {
        &self.mean
    }

    /// The sample covariance `Sigma_hat` (divisor `n - 1`).
    pub fn cov(&self) -> &DMatrix<f64> {
        &self.cov
    }

    /// The number of samples `N_k`.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The dimension `n` of `delta`.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `N(mu_hat, Sigma_hat)`.
    pub fn gaussian(&self) -> Gaussian {
        Gaussian::from_trusted(self.mean.clone(), self.cov.clone())
    }
}

impl EstimatedMode {
    /// The moments of `offset - delta` for the samples of `delta` these moments came from:
    /// mean `offset - mu_hat`, the same covariance and count. Opposite faces of a box have
    /// `delta_3 = offset - delta_1` for every sample (the same normal negated, offsets summing
    /// to a constant), so their moments need one estimate.
    ///
    /// ```
    /// use nalgebra::dvector;
    /// use riskcone_uncertainty::EstimatedMode;
    /// let m = EstimatedMode::from_arrays(&[[1.0, 0.0], [3.0, 2.0]])?;
    /// let o = m.opposite(&[0.0, 10.0])?;
    /// // From the samples (-1, 10) and (-3, 8) directly: mean (-2, 9), the same covariance.
    /// assert_eq!(o.mean(), &dvector![-2.0, 9.0]);
    /// assert_eq!(o.cov(), m.cov());
    /// # Ok::<(), riskcone_uncertainty::UncertaintyError>(())
    /// ```
    ///
    /// Errors: an offset of another dimension, a non-finite result.
    pub fn opposite(&self, offset: &[f64]) -> Result<EstimatedMode, UncertaintyError> {
        if offset.len() != self.dim() {
            return Err(UncertaintyError::DimensionMismatch {
                what: "offset of the opposite face vs dimension of delta".into(),
                expected: self.dim(),
                got: offset.len(),
            });
        }
        let mean = DVector::from_iterator(
            offset.len(),
            offset.iter().zip(self.mean.iter()).map(|(o, m)| o - m),
        );
        if let Some(v) = mean.iter().find(|v| !v.is_finite()) {
            return Err(UncertaintyError::NonFinite {
                what: "mean of the opposite face".into(),
                value: *v,
            });
        }
        Ok(EstimatedMode {
            mean,
            cov: self.cov.clone(),
            n: self.n,
        })
    }
}

/// Sample mean and covariance (divisor `n - 1`) of fixed-size samples in one pass, without
/// storing them (the face coefficients of every sampled pose, estimated as the poses are read).
///
/// Sums of the samples and of their products are taken about the first sample (shifted
/// sums), so that a large common offset (face offsets of about 1e3 m) does not cancel digits:
/// the result equals the two-pass estimate of [`EstimatedMode::from_arrays`] to round-off, and
/// a coordinate that never changes gets exactly zero variance, as there.
///
/// ```
/// use riskcone_uncertainty::{EstimatedMode, MomentAccumulator};
/// let samples = [[1.0, 2.0], [3.0, 6.0], [5.0, 7.0]];
/// let mut acc = MomentAccumulator::<2>::new();
/// for s in &samples {
///     acc.push(s);
/// }
/// let m = acc.estimate()?;
/// // By hand: mean (3, 5), deviations (-2, -3), (0, 1), (2, 2), divisor 2.
/// assert_eq!(m.mean().as_slice(), &[3.0, 5.0]);
/// assert_eq!(m.cov()[(0, 1)], 5.0);
/// # Ok::<(), riskcone_uncertainty::UncertaintyError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct MomentAccumulator<const D: usize> {
    shift: [f64; D],
    sum: [f64; D],
    products: [[f64; D]; D],
    n: usize,
    non_finite: Option<(usize, usize, f64)>,
}

impl<const D: usize> Default for MomentAccumulator<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize> MomentAccumulator<D> {
    /// No samples yet.
    pub fn new() -> Self {
        Self {
            shift: [0.0; D],
            sum: [0.0; D],
            products: [[0.0; D]; D],
            n: 0,
            non_finite: None,
        }
    }

    /// Samples so far.
    pub fn count(&self) -> usize {
        self.n
    }

    /// Add one sample. A non-finite entry is remembered (the first one) and makes
    /// [`estimate`](Self::estimate) fail; the sums then skip that sample.
    #[inline]
    pub fn push(&mut self, x: &[f64; D]) {
        if let Some(j) = x.iter().position(|v| !v.is_finite()) {
            if self.non_finite.is_none() {
                self.non_finite = Some((self.n, j, x[j]));
            }
            self.n += 1;
            return;
        }
        if self.n == 0 {
            self.shift = *x;
        }
        let mut d = [0.0; D];
        for j in 0..D {
            d[j] = x[j] - self.shift[j];
            self.sum[j] += d[j];
        }
        // Upper triangle only; estimate mirrors it.
        for r in 0..D {
            for c in r..D {
                self.products[r][c] += d[r] * d[c];
            }
        }
        self.n += 1;
    }

    /// The mean and covariance (divisor `n - 1`) of the samples pushed.
    ///
    /// Errors: `D = 0`, fewer than 2 samples, a non-finite sample entry (named by sample and
    /// coordinate), moments that overflow.
    pub fn estimate(&self) -> Result<EstimatedMode, UncertaintyError> {
        if D == 0 {
            return Err(UncertaintyError::Empty {
                what: "sample dimension".into(),
            });
        }
        if let Some((i, j, value)) = self.non_finite {
            return Err(UncertaintyError::NonFinite {
                what: format!("sample {i}, coordinate {j}"),
                value,
            });
        }
        let n = self.n;
        if n < 2 {
            return Err(UncertaintyError::TooFewSamples { mode: None, got: n });
        }
        let nf = n as f64;
        let mean_shift: Vec<f64> = self.sum.iter().map(|s| s / nf).collect();
        let divisor = (n - 1) as f64;
        let mut cov = DMatrix::zeros(D, D);
        for r in 0..D {
            for c in r..D {
                // sum (d_r - dbar_r)(d_c - dbar_c) = sum d_r d_c - n dbar_r dbar_c.
                let centred = self.products[r][c] - self.sum[r] * mean_shift[c];
                let v = centred / divisor;
                cov[(r, c)] = v;
                cov[(c, r)] = v;
            }
        }
        let mean =
            DVector::from_iterator(D, self.shift.iter().zip(&mean_shift).map(|(s, m)| s + m));
        if let Some(v) = cov.iter().chain(mean.iter()).find(|v| !v.is_finite()) {
            return Err(UncertaintyError::NonFinite {
                what: "sample moments (overflow)".into(),
                value: *v,
            });
        }
        Ok(EstimatedMode { mean, cov, n })
    }
}

/// A mixture estimated from labelled samples: `(pi_k, moments of mode k)` for `k = 0..K`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatedGmm {
    modes: Vec<(f64, EstimatedMode)>,
}

impl EstimatedGmm {
    /// The one-mode mixture of `mode` (weight 1): samples of one unlabelled population.
    pub fn single(mode: EstimatedMode) -> Self {
        Self {
            modes: vec![(1.0, mode)],
        }
    }

    /// `(weight, moments)` per mode, in label order.
    pub fn modes(&self) -> &[(f64, EstimatedMode)] {
        &self.modes
    }

    /// Number of modes `K`.
    pub fn n_modes(&self) -> usize {
        self.modes.len()
    }

    /// The dimension `n` of `delta`.
    pub fn dim(&self) -> usize {
        self.modes[0].1.dim()
    }

    /// The weights `pi_k`.
    pub fn weights(&self) -> Vec<f64> {
        self.modes.iter().map(|(w, _)| *w).collect()
    }

    /// The mixture with the estimated moments taken as true (no robustification).
    pub fn to_gmm(&self) -> Gmm {
        // Weights were checked when the estimate was made.
        Gmm::from_trusted(self.modes.iter().map(|(w, m)| (*w, m.gaussian())).collect())
    }
}

impl From<EstimatedMode> for EstimatedGmm {
    /// [`EstimatedGmm::single`].
    fn from(mode: EstimatedMode) -> Self {
        EstimatedGmm::single(mode)
    }
}

fn check_finite_rows(samples: &DMatrix<f64>) -> Result<(), UncertaintyError> {
    for i in 0..samples.nrows() {
        for j in 0..samples.ncols() {
            let v = samples[(i, j)];
            if !v.is_finite() {
                return Err(UncertaintyError::NonFinite {
                    what: format!("sample {i}, coordinate {j}"),
                    value: v,
                });
            }
        }
    }
    Ok(())
}

/// Two-pass mean and covariance (divisor `n - 1`) of `n` samples; `row(i, buf)` copies sample
/// `i` into `buf` (length `dim`). The mean pass also rejects non-finite entries when `check` is
/// set. `mode` names the mode in errors. Two scratch buffers are the only allocations besides
/// the result.
fn estimate(
    n: usize,
    dim: usize,
    mode: Option<usize>,
    check: bool,
    row: impl Fn(usize, &mut [f64]),
) -> Result<EstimatedMode, UncertaintyError> {
    if dim == 0 {
        return Err(UncertaintyError::Empty {
            what: "sample dimension".into(),
        });
    }
    if n < 2 {
        return Err(UncertaintyError::TooFewSamples { mode, got: n });
    }
    let mut buf = vec![0.0; dim];
    let mut sum = vec![0.0; dim];
    for i in 0..n {
        row(i, &mut buf);
        if check {
            if let Some((j, &v)) = buf.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(UncertaintyError::NonFinite {
                    what: format!("sample {i}, coordinate {j}"),
                    value: v,
                });
            }
        }
        for (s, v) in sum.iter_mut().zip(&buf) {
            *s += v;
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();

    // Upper triangle, row-major: (0,0), (0,1), ..., (0,d-1), (1,1), ...
    let mut upper = vec![0.0; dim * (dim + 1) / 2];
    for i in 0..n {
        row(i, &mut buf);
        for (v, m) in buf.iter_mut().zip(&mean) {
            *v -= m;
        }
        let mut acc = upper.iter_mut();
        for (r, &dr) in buf.iter().enumerate() {
            // `buf` first: zip then stops without consuming an extra accumulator.
            for (&dc, a) in buf[r..].iter().zip(acc.by_ref()) {
                *a += dr * dc;
            }
        }
    }
    let divisor = (n - 1) as f64;
    let mut cov = DMatrix::zeros(dim, dim);
    let mut k = 0;
    for r in 0..dim {
        for c in r..dim {
            let v = upper[k] / divisor;
            cov[(r, c)] = v;
            cov[(c, r)] = v;
            k += 1;
        }
    }
    let mean = DVector::from_vec(mean);
    if let Some(v) = cov.iter().chain(mean.iter()).find(|v| !v.is_finite()) {
        return Err(UncertaintyError::NonFinite {
            what: "sample moments (overflow)".into(),
            value: *v,
        });
    }
    Ok(EstimatedMode { mean, cov, n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn mode_moments_match_hand_computation() {
        // Mode 0: (1, 2), (3, 6), (5, 7): mean (3, 5); deviations (-2, -3), (0, 1), (2, 2);
        // sums of products: xx = 8, xy = 10, yy = 14; divisor 2 -> [4 5; 5 7].
        // Mode 1: (10, 0), (12, 0): mean (11, 0), cov [2 0; 0 0] (singular).
        let samples = dmatrix![1.0, 2.0; 10.0, 0.0; 3.0, 6.0; 12.0, 0.0; 5.0, 7.0];
        let ls = LabelledSamples::new(samples, vec![0, 1, 0, 1, 0]).unwrap();
        assert_eq!(ls.counts(), vec![3, 2]);
        let est = ls.estimate().unwrap();
        assert_eq!(est.weights(), vec![0.6, 0.4]);
        let (_, m0) = &est.modes()[0];
        assert_eq!(m0.mean(), &dvector![3.0, 5.0]);
        assert_eq!(m0.cov(), &dmatrix![4.0, 5.0; 5.0, 7.0]);
        assert_eq!(m0.n(), 3);
        let (_, m1) = &est.modes()[1];
        assert_eq!(m1.mean(), &dvector![11.0, 0.0]);
        assert_eq!(m1.cov(), &dmatrix![2.0, 0.0; 0.0, 0.0]);
        // The estimate converts to a valid mixture even with a singular mode.
        assert_eq!(est.to_gmm().n_modes(), 2);
    }

    #[test]
    fn pooled_samples_ignore_labels() {
        // All five of the samples above: mean (6.2, 3); by hand, sum of squared deviations in x
        // is 5.2^2 + 3.8^2 + 3.2^2 + 5.8^2 + 1.2^2 = 86.8, divisor 4 -> 21.7.
        let samples = dmatrix![1.0, 2.0; 10.0, 0.0; 3.0, 6.0; 12.0, 0.0; 5.0, 7.0];
        let ls = LabelledSamples::new(samples, vec![0, 1, 0, 1, 0]).unwrap();
        let p = ls.pooled().unwrap();
        assert!((p.mean() - dvector![6.2, 3.0]).norm() < 1e-14);
        assert!((p.cov()[(0, 0)] - 21.7).abs() < 1e-12);
        assert_eq!(p.n(), 5);
    }

    #[test]
    fn given_weights_are_used_and_checked() {
        let samples = dmatrix![0.0; 1.0; 2.0; 3.0];
        let ls = LabelledSamples::new(samples, vec![0, 0, 1, 1]).unwrap();
        let est = ls.estimate_with_weights(&[0.3, 0.7]).unwrap();
        assert_eq!(est.weights(), vec![0.3, 0.7]);
        assert!(matches!(
            ls.estimate_with_weights(&[0.3, 0.6]),
            Err(UncertaintyError::WeightsDoNotSumToOne { .. })
        ));
        assert!(matches!(
            ls.estimate_with_weights(&[1.0]),
            Err(UncertaintyError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            ls.estimate_with_weights(&[1.2, -0.2]),
            Err(UncertaintyError::InvalidWeight { mode: Some(0), .. })
        ));
    }

    #[test]
    fn too_few_samples_names_the_mode() {
        let samples = dmatrix![0.0; 1.0; 2.0];
        // Mode 1 has one sample, mode 2 none.
        let ls = LabelledSamples::new(samples.clone(), vec![0, 1, 0]).unwrap();
        assert_eq!(
            ls.estimate().unwrap_err(),
            UncertaintyError::TooFewSamples {
                mode: Some(1),
                got: 1
            }
        );
        let ls = LabelledSamples::new(samples, vec![0, 0, 2]).unwrap();
        assert!(matches!(
            ls.estimate(),
            Err(UncertaintyError::TooFewSamples {
                mode: Some(1),
                got: 0
            })
        ));
        assert!(matches!(
            EstimatedMode::from_samples(&[dvector![1.0]]),
            Err(UncertaintyError::TooFewSamples { mode: None, got: 1 })
        ));
    }

    #[test]
    fn bad_samples_are_rejected() {
        assert!(matches!(
            LabelledSamples::new(dmatrix![0.0, f64::NAN; 1.0, 2.0], vec![0, 0]),
            Err(UncertaintyError::NonFinite { .. })
        ));
        assert!(matches!(
            LabelledSamples::new(dmatrix![0.0; 1.0], vec![0]),
            Err(UncertaintyError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            LabelledSamples::from_vectors(&[dvector![0.0, 1.0], dvector![1.0]], vec![0, 0]),
            Err(UncertaintyError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            EstimatedMode::from_samples(&[dvector![0.0, 1.0], dvector![1.0, f64::INFINITY]]),
            Err(UncertaintyError::NonFinite { .. })
        ));
        assert!(matches!(
            EstimatedMode::from_arrays(&[[0.0, 1.0], [1.0e200, -1.0e200], [-1.0e200, 0.0]]),
            Err(UncertaintyError::NonFinite { .. })
        ));
        assert!(matches!(
            LabelledSamples::new(DMatrix::zeros(0, 2), vec![]),
            Err(UncertaintyError::Empty { .. })
        ));
    }

    #[test]
    fn one_pass_accumulator_matches_the_two_pass_estimate() {
        // Face-like samples: b about 1e3 with a spread of a few metres, one coordinate
        // constant. The reference is the two-pass estimate (a second method) and, for the
        // variance of t, a direct count.
        let rows: Vec<[f64; 3]> = (0..5000)
            .map(|i| {
                let t = ((i * 37) % 101) as f64 / 10.0 - 5.0;
                [0.6 + t * 1e-3, 0.8, 1000.0 + t * 0.5 + (i % 3) as f64]
            })
            .collect();
        let mut acc = MomentAccumulator::<3>::new();
        for r in &rows {
            acc.push(r);
        }
        assert_eq!(acc.count(), 5000);
        let one = acc.estimate().unwrap();
        let two = EstimatedMode::from_arrays(&rows).unwrap();
        assert_eq!(one.n(), two.n());
        for k in 0..3 {
            assert!((one.mean()[k] - two.mean()[k]).abs() <= 1e-13 * two.mean()[k].abs());
        }
        let scale = two.cov().amax();
        assert!((one.cov() - two.cov()).amax() <= 1e-12 * scale);
        // The constant coordinate: exactly zero variance and covariances, as two-pass.
        for k in 0..3 {
            assert_eq!(one.cov()[(1, k)], 0.0);
            assert_eq!(one.cov()[(k, 1)], 0.0);
        }
        assert_eq!(one.mean()[1], 0.8);
        let ts: Vec<f64> = (0..5000)
            .map(|i| ((i * 37) % 101) as f64 / 10.0 - 5.0)
            .collect();
        let tm = ts.iter().sum::<f64>() / 5000.0;
        let tv = ts.iter().map(|t| (t - tm) * (t - tm)).sum::<f64>() / 4999.0;
        assert!((one.cov()[(0, 0)] - tv * 1e-6).abs() < 1e-12 * tv * 1e-6);
    }

    #[test]
    fn accumulator_errors() {
        let mut acc = MomentAccumulator::<2>::new();
        assert!(matches!(
            acc.estimate(),
            Err(UncertaintyError::TooFewSamples { got: 0, .. })
        ));
        acc.push(&[1.0, 2.0]);
        assert!(matches!(
            acc.estimate(),
            Err(UncertaintyError::TooFewSamples { got: 1, .. })
        ));
        acc.push(&[1.0, f64::NAN]);
        acc.push(&[3.0, 4.0]);
        match acc.estimate() {
            Err(UncertaintyError::NonFinite { what, .. }) => {
                assert_eq!(what, "sample 1, coordinate 1")
            }
            other => panic!("{other:?}"),
        }
        let mut big = MomentAccumulator::<1>::new();
        for v in [1.0e200, -1.0e200, 0.0] {
            big.push(&[v]);
        }
        assert!(matches!(
            big.estimate(),
            Err(UncertaintyError::NonFinite { .. })
        ));
    }

    #[test]
    fn opposite_face_moments_equal_those_of_the_reflected_samples() {
        // delta' = offset - delta sample by sample, estimated directly (the reference).
        let rows: Vec<[f64; 3]> = (0..200)
            .map(|i| {
                let t = (i % 13) as f64 - 6.0;
                [0.6 + t * 0.01, -0.8 + t * 0.02, 30.0 + t * 0.7]
            })
            .collect();
        let offset = [0.0, 0.0, 7.5];
        let reflected: Vec<[f64; 3]> = rows
            .iter()
            .map(|r| [offset[0] - r[0], offset[1] - r[1], offset[2] - r[2]])
            .collect();
        let m = EstimatedMode::from_arrays(&rows).unwrap();
        let direct = EstimatedMode::from_arrays(&reflected).unwrap();
        let o = m.opposite(&offset).unwrap();
        assert_eq!(o.n(), direct.n());
        assert!((o.mean() - direct.mean()).amax() < 1e-13);
        assert!((o.cov() - direct.cov()).amax() < 1e-13);
        assert!(matches!(
            m.opposite(&[1.0]),
            Err(UncertaintyError::DimensionMismatch { .. })
        ));
    }

    #[test]
    fn three_input_forms_agree_and_survive_a_large_offset() {
        // Face-like coefficients with b about 1e3 and a small spread: the two-pass estimate
        // keeps the spread to round-off.
        let rows: Vec<[f64; 3]> = (0..1000)
            .map(|i| {
                let t = (i % 7) as f64 - 3.0;
                [0.6 + t * 0.0625, 0.8 - t * 0.03125, 1000.0 + t * 0.25]
            })
            .collect();
        let vecs: Vec<DVector<f64>> = rows.iter().map(|r| DVector::from_row_slice(r)).collect();
        let mat = DMatrix::from_fn(rows.len(), 3, |i, j| rows[i][j]);
        let a = EstimatedMode::from_arrays(&rows).unwrap();
        let b = EstimatedMode::from_samples(&vecs).unwrap();
        let c = EstimatedMode::from_rows(&mat).unwrap();
        assert_eq!(a, b);
        assert_eq!(a, c);
        // t takes -3..=3 cyclically over 1000 samples; its sample variance by direct count:
        let ts: Vec<f64> = (0..1000).map(|i| (i % 7) as f64 - 3.0).collect();
        let tm = ts.iter().sum::<f64>() / 1000.0;
        let tv = ts.iter().map(|t| (t - tm) * (t - tm)).sum::<f64>() / 999.0;
        assert!((a.cov()[(2, 2)] - tv * 0.0625).abs() < 1e-12 * tv);
        assert!((a.cov()[(0, 2)] - tv * 0.015625).abs() < 1e-12 * tv);
        // Rank 1 (all coordinates affine in t): the factor has one column.
        assert_eq!(a.gaussian().factor().ncols(), 1);
    }
}
