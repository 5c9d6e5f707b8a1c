//! GMB placements per second on the paper's cluster (84 devices, 24 memories) with 129
//! scene blocks and 10,000 queued jobs, and what planning a 2 s horizon costs against the
//! horizon itself (goal: under 1%). Baseline in the same run: round-robin on the same problem.

use criterion::{BatchSize, Criterion, criterion_group};
use kairos_benches::fig7_problem;
use kairos_runtime::Seconds;
use kairos_runtime::sched::{Gmb, GmbConfig, RoundRobin};
use std::path::Path;
use std::time::Instant;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn planning(c: &mut Criterion) {
    let mut g = c.benchmark_group("plan-2s-horizon-fig7-129-blocks-10k-jobs");
    g.sample_size(10);
    g.bench_function("gmb", |b| {
        b.iter_batched(|| fig7_problem(root(), 129, 10_000, 1), |mut p| p.plan(&mut Gmb::new(GmbConfig::default())), BatchSize::LargeInput)
    });
    g.bench_function("round-robin", |b| {
        b.iter_batched(|| fig7_problem(root(), 129, 10_000, 1), |mut p| p.plan(&mut RoundRobin::default()), BatchSize::LargeInput)
    });
    g.finish();
}

/// The figure the goal is stated in, measured directly and printed.
fn summary() {
    let runs = 5;
    let mut best = f64::INFINITY;
    let mut placed = 0;
    for seed in 0..runs {
        let mut p = fig7_problem(root(), 129, 10_000, seed);
        let t = Instant::now();
        placed = p.plan(&mut Gmb::new(GmbConfig { horizon: Seconds(2.0), ..GmbConfig::default() }));
        best = best.min(t.elapsed().as_secs_f64());
        let ends: Vec<f64> = p.sched.devices.iter().map(|t| t.end().0).collect();
        assert!(ends.iter().all(|&e| e >= 2.0 - 1e-9), "a device was not planned to the horizon");
    }
    let mut rr = fig7_problem(root(), 129, 10_000, 0);
    let t = Instant::now();
    let rr_placed = rr.plan(&mut RoundRobin::default());
    let rr_s = t.elapsed().as_secs_f64();
    println!(
        "summary: GMB planned a 2 s horizon on 84 devices in {:.2} ms (best of {runs}): {placed} E-jobs, {:.0} placements/s, {:.3}% of the horizon (goal < 1%); round-robin on the same problem: {:.2} ms, {rr_placed} E-jobs, GMB/round-robin time ratio {:.1}",
        best * 1e3,
        placed as f64 / best,
        100.0 * best / 2.0,
        rr_s * 1e3,
        best / rr_s
    );
}

criterion_group!(benches, planning);

fn main() {
    summary();
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
}
