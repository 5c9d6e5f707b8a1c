//! The timing model under outliers (StarPU issue 50: one timing spike must not poison the
//! model and send all work to one device).

use kairos_runtime::job::JobTable;
use kairos_runtime::sched::{Gmb, GmbConfig, PlanCtx, Scheduler};
use kairos_runtime::*;
use std::sync::Arc;

fn two_classes() -> (Dcg, Vec<JobKind>) {
    let mut b = DcgBuilder::default();
    let m = b.memory("ram", "host", Bytes(1 << 34));
    b.compute("a", "cpu", "class-a", m);
    b.compute("b", "cpu", "class-b", m);
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-3), vec![1e-8]),
    }];
    (b.build(), kinds)
}

#[test]
fn a_spike_barely_moves_the_fit_and_the_error_reports_it() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let a = dcg.class_id("class-a").unwrap();
    let truth = |s: u64| Seconds(2e-3 + 3e-8 * s as f64);
    for i in 0..40u64 {
        let size = 100_000 + 50_000 * (i % 9);
        let t = if i == 17 { truth(size) * 100.0 } else { truth(size) };
        model.observe_exec(a, KindId(0), &[Bytes(size)], t);
    }
    for size in [100_000u64, 300_000, 500_000] {
        let p = model.exec_time(a, KindId(0), &[Bytes(size)]);
        assert!((p.0 / truth(size).0 - 1.0).abs() < 0.02, "predicted {p:?} for {size}, truth {:?}", truth(size));
    }
    let e = model.error();
    assert_eq!(e.samples, 40);
    assert!(e.median_rel_error < 0.05, "{e:?}");
    assert!(e.p90_rel_error < 1.0, "{e:?}");
}

#[test]
fn small_setup_bound_jobs_leave_the_per_byte_cost_at_its_prior() {
    // The first jobs are all small: their times are the setup and noise, here slightly
    // falling with size. A free fit makes the per-byte cost nothing, and a job a million
    // times larger would be planned at the setup alone.
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let a = dcg.class_id("class-a").unwrap();
    for i in 0..40u64 {
        let size = 1_000 + 1_000 * (i % 8);
        model.observe_exec(a, KindId(0), &[Bytes(size)], Seconds(1.2e-3 - 1e-6 * (i % 8) as f64));
    }
    let big = Bytes(400_000_000);
    let p = model.exec_time(a, KindId(0), &[big]);
    let prior = kinds[0].cost.time(&[big]);
    assert!(p.0 > 0.5 * prior.0, "planned {p:?} for 400 MB, the prior says {prior:?}");
    // The setup, which the samples do show, is learned.
    let small = model.exec_time(a, KindId(0), &[Bytes(1_000)]);
    assert!((small.0 / 1.2e-3 - 1.0).abs() < 0.05, "{small:?}");
}

#[test]
fn refits_stay_within_the_exec_bound_of_the_prior() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let a = dcg.class_id("class-a").unwrap();
    // Measured 1000x slower than the prior, sizes spread enough to fit both terms.
    for i in 0..40u64 {
        let size = Bytes(100_000 + 100_000 * (i % 8));
        model.observe_exec(a, KindId(0), &[size], kinds[0].cost.time(&[size]) * 1000.0);
    }
    let size = Bytes(500_000);
    let ratio = model.exec_time(a, KindId(0), &[size]).0 / kinds[0].cost.time(&[size]).0;
    assert!((ratio / EXEC_BOUND - 1.0).abs() < 1e-6, "{ratio}");
}

#[test]
fn after_a_spike_gmb_still_balances_two_equal_devices() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let (a, b) = (dcg.class_id("class-a").unwrap(), dcg.class_id("class-b").unwrap());
    for i in 0..20u64 {
        let size = Bytes(100_000 + 10_000 * i);
        let t = kinds[0].cost.time(&[size]);
        model.observe_exec(b, KindId(0), &[size], t);
        // Device a had one enormous spike among otherwise identical timings.
        model.observe_exec(a, KindId(0), &[size], if i == 3 { t * 1000.0 } else { t });
    }
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "x".into(), semantics: Semantics::Replicable, merge: None });
    let mut sched = Schedule::new(&dcg);
    let mut jobs = JobTable::default();
    for i in 0..200 {
        let d = data.add(DataInfo { name: format!("x{i}"), class, size: Bytes(200_000), merge_key: 0, tag: None });
        sched.place_initial(MemId(0), d, Bytes(200_000), false, Seconds::ZERO).unwrap();
        jobs.submit(JobSpec { kind: KindId(0), inputs: vec![d], ..Default::default() }, None, false, Seconds::ZERO);
    }
    let runnable = vec![vec![true, true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(1.0), ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    let on_a = sched.execs.iter().filter(|e| e.device == DevId(0)).count() as f64;
    let total = sched.execs.len() as f64;
    assert!(total > 50.0);
    assert!((on_a / total - 0.5).abs() < 0.05, "{on_a} of {total} jobs on the device with the spike");
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// A 100 Mb link (0.3 ms, 12.5 MB/s) whose first transfers are small, latency-dominated and
/// fast (a quiet moment): the refit must not believe the link got a hundred times faster.
/// Issue 12 measured planned LAN times off by up to 746× before refits were bounded.
#[test]
fn a_few_small_fast_transfers_cannot_make_a_slow_link_look_fast() {
    let mut b = DcgBuilder::default();
    let (m0, m1) = (b.memory("a", "host", Bytes(1 << 30)), b.memory("b", "host", Bytes(1 << 30)));
    let c = b.channel(m0, m1, Seconds(3e-4), BytesPerSec(12.5e6));
    let dcg = b.build();
    let mut model = TimingModel::new(&dcg, vec![]);
    for i in 0..12u64 {
        model.observe_transfer(c, Bytes(200 + 10 * i), Seconds(2e-6));
    }
    let p = model.channel(c);
    assert!(p.bandwidth.0 <= 12.5e6 * CHANNEL_BOUND * 1.0001, "{p:?}");
    assert!(p.latency.0 >= 3e-4 / CHANNEL_BOUND * 0.9999, "{p:?}");
    let planned = model.transfer_time(c, Bytes(10 << 20));
    assert!(planned.0 >= 0.8 / CHANNEL_BOUND, "10 MiB planned in {planned:?} over a 12.5 MB/s link");
    // Evidence across sizes still teaches the model a link that is really twice as fast.
    for i in 0..64u64 {
        let size = Bytes((1 << 16) << (i % 8));
        model.observe_transfer(c, size, Seconds(3e-4) + size / BytesPerSec(25e6));
    }
    let p = model.channel(c);
    assert!((p.bandwidth.0 / 25e6 - 1.0).abs() < 0.05 && (p.latency.0 / 3e-4 - 1.0).abs() < 0.2, "{p:?}");
}

/// The channel stamp, by which planners keep what they derived from channel constants: it
/// moves when the constants do, and not otherwise.
#[test]
fn the_channel_stamp_moves_with_the_channel_constants() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let s0 = model.channel_stamp();
    model.observe_exec(dcg.class_id("class-a").unwrap(), KindId(0), &[Bytes(1000)], Seconds(1e-3));
    assert_eq!(model.channel_stamp(), s0, "an E-job measured changes no channel");
    let copy = model.clone();
    assert_eq!(copy.channel_stamp(), s0, "a copy has the same constants");
    assert_ne!(model.scaled(2.0).channel_stamp(), s0, "scaled channels are other constants");

    let mut b = DcgBuilder::default();
    let (m0, m1) = (b.memory("a", "host", Bytes(1 << 30)), b.memory("b", "host", Bytes(1 << 30)));
    let c = b.channel(m0, m1, Seconds(3e-4), BytesPerSec(12.5e6));
    let dcg = b.build();
    let mut model = TimingModel::new(&dcg, vec![]);
    let s1 = model.channel_stamp();
    assert_ne!(s1, s0, "another model's constants have their own stamp");
    let before = model.channel(c);
    for i in 0..8u64 {
        let size = Bytes((1 << 16) << i);
        model.observe_transfer(c, size, Seconds(3e-4) + size / BytesPerSec(25e6));
    }
    assert_ne!(model.channel(c), before);
    assert_ne!(model.channel_stamp(), s1, "a refit that moved the constants moves the stamp");
    let s2 = model.channel_stamp();
    model.learn = false;
    model.observe_transfer(c, Bytes(1 << 20), Seconds(1.0));
    assert_eq!(model.channel_stamp(), s2, "no learning, no change");
}

const SQRT_SPEC: &str = r#"
    [[node]]
    name = "n"
    memory = [ { name = "ram", kind = "host", capacity = "1 GiB" } ]
    compute = [ { name = "cpu", backend = "cpu", class = "core", count = 1, memory = "ram" } ]
    [[timing.exec]]
    class = "core"
    kind = "intersect"
    setup = "10 us"
    rate = [0, "500 MB/s"]
    per_sqrt_byte = SQRT
"#;

fn sqrt_spec(sqrt: &str) -> Result<ClusterSpec, String> {
    let mut reg = Registry::new();
    reg.add_known_memory("host", MemoryProps::HOST, "test").unwrap();
    reg.add_known_compute("cpu", &[KernelFormat::HOST], "test").unwrap();
    ClusterSpec::parse(&SQRT_SPEC.replace("SQRT", sqrt), "sqrt.toml".as_ref(), &reg).map_err(|e| e.to_string())
}

#[test]
fn a_specs_square_root_terms_reach_the_exec_time() {
    let spec = sqrt_spec("[0.0, 2e-7]").unwrap();
    let p = &spec.exec[0].params;
    let t = p.time(&[Bytes(1 << 20), Bytes(10_000)]);
    let want = 10e-6 + 10_000.0 / 500e6 + 2e-7 * 100.0;
    assert!((t.0 - want).abs() < 1e-12, "{t:?} against {want}");
    assert!(!p.is_linear());
    assert!(sqrt_spec("[]").unwrap().exec[0].params.is_linear());
}

#[test]
fn a_negative_square_root_term_is_refused_naming_its_entry() {
    let e = sqrt_spec("[0.0, -1e-7]").unwrap_err();
    assert!(e.contains("sqrt.toml") && e.contains("per_sqrt_byte") && e.contains("core") && e.contains("intersect"), "{e}");
}

#[test]
fn an_online_refit_keeps_the_square_root_terms_of_its_prior() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let a = dcg.class_id("class-a").unwrap();
    model.set_exec(a, KindId(0), ExecParams { setup: Seconds(1e-5), per_byte: vec![1e-9], per_sqrt_byte: vec![1e-7] });
    // This machine runs the kind with twice the prior's bend and half its line.
    let truth = |s: u64| Seconds(1e-5 + 0.5e-9 * s as f64 + 2e-7 * (s as f64).sqrt());
    for i in 0..64u64 {
        let size = 1u64 << (8 + i % 14);
        model.observe_exec(a, KindId(0), &[Bytes(size)], truth(size));
    }
    assert!(!model.exec_params(a, KindId(0)).is_linear(), "{:?}", model.exec_params(a, KindId(0)));
    for size in [1u64 << 9, 1 << 14, 1 << 20] {
        let p = model.exec_time(a, KindId(0), &[Bytes(size)]);
        assert!((p.0 / truth(size).0 - 1.0).abs() < 0.02, "predicted {p:?} for {size}, truth {:?}", truth(size));
    }
}

#[test]
fn a_block_that_runs_slower_than_its_kinds_others_gets_its_own_factor() {
    let (dcg, kinds) = two_classes();
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let a = dcg.class_id("class-a").unwrap();
    let d = dcg.dev_ids().next().unwrap();
    let (plain, dense, quiet) = (DataId(1), DataId(2), DataId(3));
    let base = |s: u64| 1e-3 + 1e-8 * s as f64;
    // The dense block's jobs take 2.5× what the plain one's of the same size take.
    for i in 0..48u64 {
        let size = 50_000 + 10_000 * (i % 7);
        let (block, k) = [(plain, 1.0), (dense, 2.5), (quiet, 1.0)][(i % 3) as usize];
        model.observe_exec_on(d, a, KindId(0), Some(block), &[Bytes(size)], Seconds(k * base(size)));
    }
    let f = |x| model.data_factor(KindId(0), Some(x));
    assert!((f(dense) / f(plain) - 2.5).abs() < 0.05, "dense {} plain {}", f(dense), f(plain));
    assert_eq!(f(quiet), f(plain), "blocks that run alike share a factor");
    assert_eq!(model.data_factor(KindId(0), Some(DataId(9))), 1.0, "an unmeasured block is the kind's");
    assert_eq!(model.data_factor(KindId(0), None), 1.0);
    let size = 80_000;
    let planned = model.exec_time_on(d, a, KindId(0), Some(dense), &[Bytes(size)]).0;
    assert!((planned / (2.5 * base(size)) - 1.0).abs() < 0.05, "planned {planned}, took {}", 2.5 * base(size));
}
