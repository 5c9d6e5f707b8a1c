//! Sampling: counter-based random numbers, cosine-weighted bounces, the power heuristic.

use glam::Vec3;
use kairos_runtime::rng;

/// The random numbers of one path vertex, keyed by (seed, pixel, sample, depth): the same
/// wherever and whenever they are drawn, so the image cannot depend on scheduling. The key
/// is hashed once; each number is one more mix of it with its purpose.
#[derive(Clone, Copy, Debug)]
pub struct Draws(u64);

impl Draws {
    pub fn new(seed: u64, pixel: u32, sample: u32, depth: u32) -> Draws {
        Draws(rng::hash(&[seed, pixel as u64, sample as u64, depth as u64]))
    }

    /// A uniform number in [0, 1) for `purpose`.
    pub fn uniform(&self, purpose: u64) -> f32 {
        let bits = rng::mix(self.0 ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        (bits >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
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
