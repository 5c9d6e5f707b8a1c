//! Do two renderers agree in expectation? Given several independent renders from each side,
//! every block of pixels and channel gets a Welch t-test of its mean; the test fails if any
//! block differs beyond a Bonferroni-corrected level, if the block p-values are not uniform
//! (Kolmogorov–Smirnov), if a whole-image channel mean differs (Welch again), or if a block
//! that is constant on both sides (a sky seen directly) differs beyond float error. This is the
//! procedure of `../shared/REFERENCE.md`; a test built on it must also show that it rejects a
//! deliberately biased image.

use crate::render::Image;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

#[derive(Clone, Debug, Serialize)]
pub struct Agreement {
    pub blocks: usize,
    /// The smallest block p-value and the level it had to stay above (α / tests).
    pub min_block_p: f64,
    pub block_level: f64,
    /// The KS statistic of the block p-values against uniform, and its critical value at α.
    pub ks: f64,
    pub ks_critical: f64,
    /// Block channels without noise on either side (a sky seen directly), tested for equality
    /// to float error instead; and how many of them differ.
    pub constant_blocks: usize,
    pub constant_blocks_off: usize,
    /// Per channel: relative difference of the whole-image means (B/A − 1) and its p-value.
    pub mean_rel_diff: [f64; 3],
    pub mean_p: [f64; 3],
    pub mean_level: f64,
    pub agree: bool,
}

/// Mean and variance of the mean, over `xs`.
fn mean_var(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v / n)
}

/// Relative error of a pixel mean from float summation alone: two renderers that both see
/// a constant (a sky, with no noise at all) differ by this much, not by chance.
const FLOAT_REL_ERROR: f64 = 1e-5;

/// For a block that is constant on both sides (every render gives the same value, to float
/// error), whether the two constants are equal; `None` for a block with noise.
fn constant_equal(a: &[f64], b: &[f64]) -> Option<bool> {
    let flat = |xs: &[f64]| {
        let m = mean_var(xs).0;
        xs.iter().all(|x| (x - m).abs() <= FLOAT_REL_ERROR * m.abs()).then_some(m)
    };
    let (ma, mb) = (flat(a)?, flat(b)?);
    Some((ma - mb).abs() <= FLOAT_REL_ERROR * ma.abs().max(mb.abs()))
}

/// Two-sided p-value of Welch's t-test between samples `a` and `b`.
fn welch(a: &[f64], b: &[f64]) -> f64 {
    let ((ma, va), (mb, vb)) = (mean_var(a), mean_var(b));
    let se2 = va + vb;
    if se2 <= 0.0 {
        return if ma == mb { 1.0 } else { 0.0 };
    }
    let t = (ma - mb) / se2.sqrt();
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let dof = se2 * se2 / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let dist = StudentsT::new(0.0, 1.0, dof.max(1.0)).expect("a positive dof");
    2.0 * (1.0 - dist.cdf(t.abs()))
}

/// The Kolmogorov–Smirnov distance of `ps` from the uniform distribution on [0, 1].
fn ks_uniform(ps: &mut [f64]) -> f64 {
    ps.sort_by(f64::total_cmp);
    let n = ps.len() as f64;
    ps.iter().enumerate().map(|(i, &p)| ((i as f64 + 1.0) / n - p).max(p - i as f64 / n)).fold(0.0, f64::max)
}

/// Tests renders `a` against renders `b` (at least two each, all the same size) over
/// `block`×`block` pixel blocks at significance `alpha`.
pub fn agree(a: &[Image], b: &[Image], block: u32, alpha: f64) -> Result<Agreement, String> {
    let first = a.first().ok_or("no renders on side A")?;
    let (w, h) = (first.width, first.height);
    if a.len() < 2 || b.len() < 2 {
        return Err("each side needs at least two independent renders".into());
    }
    if a.iter().chain(b).any(|i| (i.width, i.height) != (w, h)) {
        return Err("renders of different sizes".into());
    }
    let block_means = |img: &Image, bx: u32, by: u32, c: usize| {
        let (mut s, mut n) = (0.0, 0usize);
        for y in by * block..((by + 1) * block).min(h) {
            for x in bx * block..((bx + 1) * block).min(w) {
                s += img.rgb[(y * w + x) as usize][c] as f64;
                n += 1;
            }
        }
        s / n as f64
    };
    // Constant blocks (an unoccluded sky) are not random: they must be equal to float error
    // and stay out of the p-values, whose uniformity the KS test checks.
    // The KS test needs independent p-values: blocks are (disjoint pixels), a block's three
    // channels are not (the same paths carry them), so it sees one p-value per block, of the
    // channels' sum; the Bonferroni test sees every channel.
    let (mut ps, mut block_ps, mut constant_blocks, mut constant_blocks_off) = (Vec::new(), Vec::new(), 0, 0);
    for by in 0..h.div_ceil(block) {
        for bx in 0..w.div_ceil(block) {
            let (mut sa, mut sb) = (vec![0.0; a.len()], vec![0.0; b.len()]);
            for c in 0..3 {
                let xa: Vec<f64> = a.iter().map(|i| block_means(i, bx, by, c)).collect();
                let xb: Vec<f64> = b.iter().map(|i| block_means(i, bx, by, c)).collect();
                sa.iter_mut().zip(&xa).for_each(|(s, x)| *s += x);
                sb.iter_mut().zip(&xb).for_each(|(s, x)| *s += x);
                match constant_equal(&xa, &xb) {
                    Some(equal) => {
                        constant_blocks += 1;
                        constant_blocks_off += usize::from(!equal);
                    }
                    None => ps.push(welch(&xa, &xb)),
                }
            }
            if constant_equal(&sa, &sb).is_none() {
                block_ps.push(welch(&sa, &sb));
            }
        }
    }
    let tests = ps.len().max(1);
    let block_level = alpha / tests as f64;
    let min_block_p = ps.iter().copied().fold(1.0, f64::min);
    let ks = ks_uniform(&mut block_ps);
    // Asymptotic critical value of the one-sample KS statistic: sqrt(-ln(α/2) / 2) / sqrt(n).
    let ks_critical = (-(alpha / 2.0).ln() / 2.0).sqrt() / (block_ps.len().max(1) as f64).sqrt();
    let image_mean = |img: &Image, c: usize| img.rgb.iter().map(|p| p[c] as f64).sum::<f64>() / img.rgb.len() as f64;
    let mean_level = alpha / 3.0;
    let (mut mean_rel_diff, mut mean_p) = ([0.0; 3], [1.0; 3]);
    for c in 0..3 {
        let xa: Vec<f64> = a.iter().map(|i| image_mean(i, c)).collect();
        let xb: Vec<f64> = b.iter().map(|i| image_mean(i, c)).collect();
        mean_rel_diff[c] = mean_var(&xb).0 / mean_var(&xa).0 - 1.0;
        mean_p[c] = match constant_equal(&xa, &xb) {
            Some(equal) => f64::from(u8::from(equal)),
            None => welch(&xa, &xb),
        };
    }
    let agree = min_block_p >= block_level && ks <= ks_critical && mean_p.iter().all(|&p| p >= mean_level) && constant_blocks_off == 0;
    let blocks = (ps.len() + constant_blocks) / 3;
    Ok(Agreement {
        blocks,
        min_block_p,
        block_level,
        ks,
        ks_critical,
        constant_blocks,
        constant_blocks_off,
        mean_rel_diff,
        mean_p,
        mean_level,
        agree,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noisy image around a gradient: pixel = truth × scale × (1 + noise), noise from `seed`.
    fn noisy(seed: u64, scale: f32) -> Image {
        let (w, h) = (32, 32);
        let rgb = (0..w * h)
            .map(|i| {
                let truth = 0.2 + (i % w) as f32 / w as f32;
                let mut px = [0.0; 3];
                for (c, v) in px.iter_mut().enumerate() {
                    let u = kairos_runtime::rng::unit_f64(kairos_runtime::rng::hash(&[seed, i as u64, c as u64])) as f32;
                    *v = truth * scale * (1.0 + 0.5 * (u - 0.5));
                }
                px
            })
            .collect();
        Image { width: w, height: h, rgb }
    }

    #[test]
    fn the_same_distribution_agrees_and_a_one_percent_bias_does_not() {
        let a: Vec<Image> = (0..8).map(|s| noisy(s, 1.0)).collect();
        let b: Vec<Image> = (100..108).map(|s| noisy(s, 1.0)).collect();
        let same = agree(&a, &b, 8, 0.01).unwrap();
        assert!(same.agree, "{same:?}");
        let biased: Vec<Image> = (100..108).map(|s| noisy(s, 1.01)).collect();
        let off = agree(&a, &biased, 8, 0.01).unwrap();
        assert!(!off.agree, "{off:?}");
        assert!((off.mean_rel_diff[0] - 0.01).abs() < 0.003, "{off:?}");
    }

    /// Constant pixels (a sky both renderers see exactly) agree when they differ in the last
    /// bits, and disagree when they differ by a bias.
    #[test]
    fn constant_blocks_agree_to_float_error_only() {
        let flat = |v: f32| Image { width: 16, height: 16, rgb: vec![[v; 3]; 256] };
        let a: Vec<Image> = (0..8).map(|_| flat(0.7000004)).collect();
        let b: Vec<Image> = (0..8).map(|_| flat(0.7)).collect();
        assert!(agree(&a, &b, 8, 0.01).unwrap().agree);
        let c: Vec<Image> = (0..8).map(|_| flat(0.7 * 1.001)).collect();
        assert!(!agree(&a, &c, 8, 0.01).unwrap().agree);
    }

    #[test]
    fn refuses_what_cannot_be_tested() {
        let a = vec![noisy(0, 1.0)];
        assert!(agree(&a, &a, 8, 0.01).is_err());
        assert!(agree(&[], &a, 8, 0.01).is_err());
    }
}
