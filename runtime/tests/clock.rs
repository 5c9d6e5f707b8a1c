//! The virtual clock: deterministic given its seed, charged with planning time, perturbed by
//! noise and faults as its spec says.

use kairos_runtime::testing::*;
use kairos_runtime::*;

const SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "disk", kind = "disk", capacity = "1 TB", holds = ["scene"] },
               { name = "ram",  kind = "host", capacity = "200 MiB" } ]
    compute = [ { name = "cpu", backend = "cpu", class = "core", count = 3, memory = "ram" } ]
    channel = [ { from = "disk", to = "ram", kind = "disk", latency = "8 ms", bandwidth = "130 MB/s" } ]
    [truth]
    noise = NOISE
    seed = 9
"#;

fn run(noise: f64, opts: RunOptions) -> Report {
    let mut reg = Registry::new();
    for (r, n) in [(Role::Memory, "disk"), (Role::Channel, "disk")] {
        reg.add_known(r, n, "test").unwrap();
    }
    reg.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    let spec = ClusterSpec::parse(&SPEC.replace("NOISE", &noise.to_string()), "clock.toml".as_ref(), &reg).unwrap();
    let mut rt = Runtime::new(&spec);
    let disk = rt.dcg().find_memory("n.disk").unwrap();
    let w = ray_workload(&mut rt, &[10_000_000; 6], &[disk; 6], 20_000, 3);
    let out = rt.run(&reg, &RunOptions { validate: true, ..opts }).unwrap();
    w.check().unwrap();
    out.report
}

fn exact() -> RunOptions {
    RunOptions { sched_time_scale: 0.0, ..Default::default() }
}

#[test]
fn same_seed_same_run() {
    let (a, b) = (run(0.1, exact()), run(0.1, exact()));
    assert_eq!(a.makespan_s, b.makespan_s);
    assert_eq!(a.jobs_run, b.jobs_run);
    assert_eq!(a.bytes_moved, b.bytes_moved);
}

#[test]
fn planning_time_is_charged_to_the_virtual_clock() {
    let free = run(0.0, exact());
    let costly = run(0.0, RunOptions { sched_time_scale: 1000.0, ..Default::default() });
    assert!(costly.scheduler_s > 0.0);
    assert!(
        costly.makespan_s > free.makespan_s + 0.5 * costly.scheduler_s * 1000.0 / costly.planning_rounds as f64,
        "{} vs {}",
        costly.makespan_s,
        free.makespan_s
    );
}

#[test]
fn noise_shows_in_the_models_error() {
    let quiet = run(0.0, exact());
    let noisy = run(0.2, exact());
    assert!(quiet.model.median_rel_error < 0.02, "{:?}", quiet.model);
    assert!(noisy.model.median_rel_error > 0.05 && noisy.model.median_rel_error < 0.4, "{:?}", noisy.model);
}

#[test]
fn a_device_that_slows_down_mid_run_gets_less_work() {
    let base = run(0.0, exact());
    let faults = vec![(Seconds(0.0), Fault::SlowDevice { prefix: "n.cpu0".into(), factor: 20.0 })];
    let slow = run(0.0, RunOptions { faults, ..exact() });
    assert!(slow.makespan_s > base.makespan_s, "{} vs {}", slow.makespan_s, base.makespan_s);
    let jobs: Vec<u64> = slow.devices.iter().map(|d| d.jobs).collect();
    assert!(jobs[0] < jobs[1] && jobs[0] < jobs[2], "the slowed device should do the least: {jobs:?}");
    let faults = vec![(Seconds(0.0), Fault::SlowChannel { prefix: "n.disk->".into(), factor: 100.0 })];
    let starved = run(0.0, RunOptions { faults, ..exact() });
    assert!(starved.makespan_s > 10.0 * base.makespan_s, "{} vs {}", starved.makespan_s, base.makespan_s);
}

/// GMB that records when each round starts and how long its own planning took.
#[derive(Debug)]
struct Recording(sched::Gmb);

static ROUNDS: parking_lot::Mutex<Vec<(Seconds, f64)>> = parking_lot::Mutex::new(Vec::new());

impl sched::Scheduler for Recording {
    fn name(&self) -> &str {
        "recording"
    }
    fn plan(&mut self, ctx: &mut sched::PlanCtx<'_>) -> Result<(), sched::PlaceError> {
        let t0 = std::time::Instant::now();
        let now = ctx.now;
        let r = self.0.plan(ctx);
        ROUNDS.lock().push((now, t0.elapsed().as_secs_f64()));
        r
    }
}

/// One planner: a round starts only when the previous round's charge has ended (work that
/// arrived meanwhile waits for it), so no two rounds overlap on the virtual clock.
#[test]
fn a_round_starts_when_the_previous_ones_charge_has_ended() {
    const SCALE: f64 = 1000.0;
    let mut reg = Registry::new();
    for (r, n) in [(Role::Memory, "disk"), (Role::Channel, "disk")] {
        reg.add_known(r, n, "test").unwrap();
    }
    reg.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    reg.add_scheduler("test", "recording", "gmb, recorded", |o| {
        Box::new(Recording(sched::Gmb::new(sched::GmbConfig { horizon: o.horizon, ..Default::default() })))
    })
    .unwrap();
    let spec = ClusterSpec::parse(&SPEC.replace("NOISE", "0").replace("count = 3", "count = 16"), "clock.toml".as_ref(), &reg).unwrap();
    let mut rt = Runtime::new(&spec);
    let disk = rt.dcg().find_memory("n.disk").unwrap();
    let w = ray_workload(&mut rt, &[1_000_000; 12], &[disk; 12], 20_000, 3);
    let mut opts = RunOptions { scheduler: "recording".into(), sched_time_scale: SCALE, validate: true, ..Default::default() };
    // A short horizon: devices run dry one by one, while a round is being charged.
    opts.sched.horizon = Seconds(1e-3);
    let out = rt.run(&reg, &opts).unwrap();
    w.check().unwrap();
    let rounds = ROUNDS.lock().clone();
    assert!(rounds.len() > 3, "{} rounds", rounds.len());
    for p in rounds.windows(2) {
        let ((t0, wall), (t1, _)) = (p[0], p[1]);
        assert!(t1.0 >= t0.0 + wall * SCALE * (1.0 - 1e-9), "a round at {t1:?} while the one of {t0:?} was charged for {} s", wall * SCALE);
    }
    assert!(out.report.scheduler_s * SCALE <= out.report.makespan_s * (1.0 + 1e-9));
}

/// A device that runs three times slower than the model says (and the model not learning
/// it) is planned as much work as its twin; the twin, run dry, takes the last of its
/// backlog instead of idling until the next round.
#[test]
fn a_device_that_runs_dry_takes_its_slow_twins_backlog() {
    const TWINS: &str = r#"
        [[node]]
        name = "n"
        memory = [ { name = "ram", kind = "host", capacity = "1 GiB", holds = ["scene"] } ]
        compute = [ { name = "cpu", backend = "cpu", class = "core", count = 2, memory = "ram" } ]
        [[truth.scale]]
        device = "n.cpu0"
        factor = 3.0
    "#;
    let mut reg = Registry::new();
    reg.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    let spec = ClusterSpec::parse(TWINS, "twins.toml".as_ref(), &reg).unwrap();
    let mut rt = Runtime::new(&spec);
    let ram = rt.dcg().find_memory("n.ram").unwrap();
    let w = ray_workload(&mut rt, &[1_000_000; 8], &[ram; 8], 20_000, 3);
    let opts = RunOptions { validate: true, learn: false, sched_time_scale: 0.0, ..Default::default() };
    let report = rt.run(&reg, &opts).unwrap().report;
    w.check().unwrap();
    assert!(report.jobs_stolen > 0, "nothing was taken from the slow device's backlog");
    // Without taking it, cpu1 idles two thirds of the run (0.16 of 0.24 s) while cpu0's
    // backlog runs late; with it, the two end together (0.12 s).
    let fast = report.devices.iter().find(|d| d.name == "n.cpu1").unwrap();
    assert!(fast.idle_s < 0.1 * report.makespan_s, "cpu1 idled {:.4} of {:.4} s", fast.idle_s, report.makespan_s);
}
