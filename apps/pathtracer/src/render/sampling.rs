//! Sampling and the top-level walk: counter-based random numbers, cosine-weighted bounces,
//! the power heuristic, and which block a ray enters next.

use glam::Vec3;
use kairos_runtime::rng;

/// A uniform number in [0, 1) keyed by (seed, pixel, sample, depth, purpose): the same
/// wherever and whenever it is drawn, so the image cannot depend on scheduling.
pub fn uniform(seed: u64, pixel: u32, sample: u32, depth: u32, purpose: u64) -> f32 {
    rng::unit_f64(rng::hash(&[seed, pixel as u64, sample as u64, depth as u64, purpose])) as f32
}

/// The block the ray enters next after `after` (an (entry, index) pair; `None`: the first),
/// in order of entry distance then index, among those it crosses before `tmax`.
pub fn next_block(blocks: &[(Vec3, Vec3)], origin: Vec3, dir: Vec3, tmax: f32, after: Option<(f32, u16)>) -> Option<(f32, u16)> {
    let inv = dir.recip();
    let later = |c: (f32, u16)| after.is_none_or(|a| c.0.total_cmp(&a.0).then(c.1.cmp(&a.1)).is_gt());
    let mut best: Option<(f32, u16)> = None;
    for (i, &(lo, hi)) in blocks.iter().enumerate() {
        let t0 = (lo - origin) * inv;
        let t1 = (hi - origin) * inv;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(tmax);
        let c = (near, i as u16);
        if near <= far && later(c) && best.is_none_or(|b| c.0.total_cmp(&b.0).then(c.1.cmp(&b.1)).is_lt()) {
            best = Some(c);
        }
    }
    best
}

/// Veach's power heuristic for a sample drawn with density `a` against one with `b`.
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

/// Cosine-weighted direction around `n`.
pub fn cosine_dir(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let (t, b) = n.any_orthonormal_pair();
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}
