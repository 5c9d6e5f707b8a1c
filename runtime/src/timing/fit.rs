//! Robust least squares for the linear timing model: `y = c0 + Σ c_i x_i`, all `c ≥ 0`.
//!
//! Iteratively reweighted least squares with Huber weights, the scale taken from the median
//! absolute deviation, so one timing spike (StarPU issue 50) carries almost no weight.
//! Coefficients that come out negative are pinned at zero and the rest refitted: a job can
//! not get faster by being given more bytes.

/// One measurement: the regressors (input sizes) and the observed time.
#[derive(Debug, Clone)]
pub struct Sample {
    pub x: Vec<f64>,
    pub y: f64,
}

/// What a residual is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weighting {
    /// Residuals in seconds: the fit follows the longest samples.
    Absolute,
    /// Residuals over the square root of each sample's time, as for a time whose spread
    /// grows with it (Poisson-like): between the other two.
    Proportional,
    /// Residuals as a fraction of each sample's time: a 10 µs job counts as much as a 10 ms
    /// one, as in the relative error the model is scored by. For jobs, whose sizes span
    /// decades and whose counts are mostly small.
    Relative,
}

/// Fits `[c0, c1, ..]` to the samples, residuals in seconds. `None` when the samples cannot
/// determine them (fewer samples than unknowns, or regressors that do not vary
/// independently).
pub fn robust_fit(samples: &[Sample], dims: usize) -> Option<Vec<f64>> {
    robust_fit_weighted(samples, dims, Weighting::Absolute)
}

/// [`robust_fit`] with residuals measured as `weighting` says. Samples measured at zero or
/// below carry no weight in a relative fit.
pub fn robust_fit_weighted(samples: &[Sample], dims: usize, weighting: Weighting) -> Option<Vec<f64>> {
    let n_unknowns = dims + 1;
    if samples.len() < n_unknowns + 1 {
        return None;
    }
    let mut informative: Vec<bool> = vec![true; n_unknowns];
    // Regressors that never vary carry no information apart from the intercept.
    for d in 0..dims {
        let first = samples[0].x.get(d).copied().unwrap_or(0.0);
        if samples.iter().all(|s| (s.x.get(d).copied().unwrap_or(0.0) - first).abs() <= 1e-12 * first.abs().max(1.0)) {
            informative[d + 1] = false;
        }
    }
    let base: Vec<f64> = match weighting {
        Weighting::Absolute => vec![1.0; samples.len()],
        Weighting::Proportional => samples.iter().map(|s| if s.y > 0.0 { 1.0 / s.y } else { 0.0 }).collect(),
        Weighting::Relative => samples.iter().map(|s| if s.y > 0.0 { 1.0 / (s.y * s.y) } else { 0.0 }).collect(),
    };
    let unit = |s: &Sample| match weighting {
        Weighting::Absolute => 1.0,
        Weighting::Proportional => s.y.max(f64::MIN_POSITIVE).sqrt(),
        Weighting::Relative => s.y.max(f64::MIN_POSITIVE),
    };
    let mut weights = vec![1.0; samples.len()];
    let mut coef = vec![0.0; n_unknowns];
    for _round in 0..12 {
        // Active-set loop for the non-negativity constraint, from scratch each round: a
        // coefficient pinned because of an outlier comes back once the outlier is down-weighted.
        let mut active = informative.clone();
        loop {
            let w: Vec<f64> = weights.iter().zip(&base).map(|(h, b)| h * b).collect();
            coef = weighted_ls(samples, &w, &active)?;
            let neg: Vec<usize> = (0..n_unknowns).filter(|&i| active[i] && coef[i] < 0.0).collect();
            if neg.is_empty() {
                break;
            }
            for i in neg {
                active[i] = false;
            }
            if !active.iter().any(|&a| a) {
                return None;
            }
        }
        let resid: Vec<f64> = samples.iter().map(|s| (s.y - predict(&coef, &s.x)) / unit(s)).collect();
        let mut abs: Vec<f64> = resid.iter().map(|r| r.abs()).collect();
        let mad = median(&mut abs);
        let scale = 1.4826 * mad;
        if scale <= 1e-15 {
            break;
        }
        let k = 1.345 * scale;
        let mut changed = false;
        for (w, r) in weights.iter_mut().zip(&resid) {
            // Residuals far out are outliers, not data: drop them entirely.
            let nw = if r.abs() > 6.0 * scale {
                0.0
            } else if r.abs() <= k {
                1.0
            } else {
                k / r.abs()
            };
            changed |= (nw - *w).abs() > 1e-6;
            *w = nw;
        }
        if !changed {
            break;
        }
    }
    Some(coef)
}

pub fn predict(coef: &[f64], x: &[f64]) -> f64 {
    coef[0] + coef[1..].iter().zip(x).map(|(c, x)| c * x).sum::<f64>()
}

/// Median of the values (reorders them). Empty input gives 0.
/// |predicted − measured| / measured for each sample measured above zero.
pub fn rel_errors(samples: &[Sample], coef: &[f64]) -> Vec<f64> {
    samples.iter().filter(|s| s.y > 0.0).map(|s| ((predict(coef, &s.x) - s.y) / s.y).abs()).collect()
}

/// The median and the 90th percentile (nearest rank) of `v`, which it sorts; 0 for none.
pub fn median_and_p90(v: &mut [f64]) -> (f64, f64) {
    let med = median(v);
    let p90 = if v.is_empty() { 0.0 } else { v[((v.len() - 1) as f64 * 0.9).round() as usize] };
    (med, p90)
}

pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Solves the weighted normal equations over the active unknowns; inactive ones are 0.
fn weighted_ls(samples: &[Sample], w: &[f64], active: &[bool]) -> Option<Vec<f64>> {
    let idx: Vec<usize> = (0..active.len()).filter(|&i| active[i]).collect();
    let m = idx.len();
    let mut a = vec![vec![0.0; m + 1]; m];
    // Scale each regressor so that bytes (1e9) and the intercept (1) stay comparable.
    let scale: Vec<f64> = idx
        .iter()
        .map(|&i| if i == 0 { 1.0 } else { samples.iter().map(|s| s.x.get(i - 1).copied().unwrap_or(0.0).abs()).fold(0.0, f64::max).max(1e-300) })
        .collect();
    let reg = |s: &Sample, j: usize| -> f64 {
        let i = idx[j];
        let v = if i == 0 { 1.0 } else { s.x.get(i - 1).copied().unwrap_or(0.0) };
        v / scale[j]
    };
    let mut total_w = 0.0;
    for (s, &wi) in samples.iter().zip(w) {
        if wi == 0.0 {
            continue;
        }
        total_w += wi;
        for (r, row) in a.iter_mut().enumerate() {
            let xr = reg(s, r);
            for (c, cell) in row.iter_mut().take(m).enumerate() {
                *cell += wi * xr * reg(s, c);
            }
            row[m] += wi * xr * s.y;
        }
    }
    if total_w == 0.0 {
        return None;
    }
    let sol = solve(a)?;
    let mut coef = vec![0.0; active.len()];
    for (j, &i) in idx.iter().enumerate() {
        coef[i] = sol[j] / scale[j];
    }
    Some(coef)
}

/// Gaussian elimination with partial pivoting on an augmented matrix.
fn solve(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let m = a.len();
    let norm = a.iter().flat_map(|r| r[..m].iter()).fold(0.0f64, |x, v| x.max(v.abs()));
    for col in 0..m {
        let piv = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() <= 1e-10 * norm.max(1e-300) {
            return None;
        }
        a.swap(col, piv);
        let pivot = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                if f != 0.0 {
                    for (x, p) in row[col..].iter_mut().zip(&pivot[col..]) {
                        *x -= f * p;
                    }
                }
            }
        }
    }
    Some((0..m).map(|i| a[i][m] / a[i][i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(setup: f64, rate: f64, xs: &[f64]) -> Vec<Sample> {
        xs.iter().map(|&x| Sample { x: vec![x], y: setup + rate * x }).collect()
    }

    #[test]
    fn recovers_an_exact_line() {
        let s = line(2e-3, 1e-8, &[1e5, 1e6, 4e6, 1e7]);
        let c = robust_fit(&s, 1).unwrap();
        assert!((c[0] - 2e-3).abs() < 1e-9, "{c:?}");
        assert!((c[1] - 1e-8).abs() < 1e-14, "{c:?}");
    }

    #[test]
    fn one_spike_does_not_move_the_fit() {
        let mut s = line(1e-3, 2e-8, &[1e5, 2e5, 5e5, 1e6, 2e6, 3e6, 5e6, 8e6]);
        s[3].y *= 100.0; // a 100× timing spike
        let c = robust_fit(&s, 1).unwrap();
        assert!((c[1] / 2e-8 - 1.0).abs() < 0.05, "rate {c:?}");
        assert!((c[0] / 1e-3 - 1.0).abs() < 0.2, "setup {c:?}");
    }

    #[test]
    fn constant_regressor_cannot_be_told_from_setup() {
        let s: Vec<Sample> = (0..5).map(|_| Sample { x: vec![1e6], y: 0.01 }).collect();
        let c = robust_fit(&s, 1).unwrap();
        assert!((c[0] - 0.01).abs() < 1e-12 && c[1] == 0.0, "{c:?}");
    }

    #[test]
    fn negative_slopes_are_pinned_at_zero() {
        // y = 5 + 0.1 x1 - 0.05 x2: a rate cannot be negative, so x2's is pinned at 0.
        let pts = [(1.0, 10.0), (2.0, 7.0), (3.0, 7.5), (4.0, 3.0), (5.0, 2.0), (6.0, 1.0)];
        let s: Vec<Sample> = pts.iter().map(|&(a, b)| Sample { x: vec![a, b], y: 5.0 + 0.1 * a - 0.05 * b }).collect();
        let c = robust_fit(&s, 2).unwrap();
        assert!(c.iter().all(|&v| v >= 0.0), "{c:?}");
        // y grows with x1 and falls with x2: the x2 coefficient is the one pinned.
        assert!(c[1] > 0.0 && c[2] == 0.0, "{c:?}");
    }

    #[test]
    fn relative_residuals_fit_the_small_jobs_an_absolute_fit_gives_up() {
        // Small jobs cost 2 + x, large ones were measured 3× off the line: seconds are
        // dominated by the large ones, fractions of each job's time are not.
        let mut s = line(2.0, 1.0, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        s.extend([1e3, 2e3, 3e3].iter().map(|&x| Sample { x: vec![x], y: 3.0 * x }));
        let med = |c: &[f64]| median(&mut rel_errors(&s[..8], c));
        let abs = robust_fit_weighted(&s, 1, Weighting::Absolute).unwrap();
        let rel = robust_fit_weighted(&s, 1, Weighting::Relative).unwrap();
        assert!(med(&rel) < 0.1, "relative {rel:?}: {}", med(&rel));
        assert!(med(&abs) > 3.0 * med(&rel), "absolute {abs:?}: {}", med(&abs));
    }

    #[test]
    fn a_square_root_regressor_is_recovered() {
        let s: Vec<Sample> = [1e2, 1e3, 1e4, 3e4, 1e5, 4e5, 1e6]
            .iter()
            .map(|&x: &f64| Sample { x: vec![x, x.sqrt()], y: 1e-6 + 2e-9 * x + 3e-7 * x.sqrt() })
            .collect();
        for w in [Weighting::Absolute, Weighting::Proportional, Weighting::Relative] {
            let c = robust_fit_weighted(&s, 2, w).unwrap();
            assert!((c[1] / 2e-9 - 1.0).abs() < 1e-6 && (c[2] / 3e-7 - 1.0).abs() < 1e-6, "{w:?}: {c:?}");
        }
    }
}
