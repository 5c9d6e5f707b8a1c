//! GMB (and the floors) end to end on the virtual clock: valid schedules, every ray
//! processed exactly once, kernels respected, starvation resolved by aging, oversized jobs
//! refused.

use kairos_runtime::route::RoutePolicy;
use kairos_runtime::sched::{Gmb, GmbConfig, Heft, PlaceError, PlanCtx, Scheduler};
use kairos_runtime::testing::*;
use kairos_runtime::*;
use proptest::prelude::*;
use std::sync::Arc;

/// A random cluster: `n` memories on a ring (so every block can reach every memory) plus
/// random chords, 1–3 devices on each, one device class per memory.
fn cluster(n: usize, devs: &[usize], chords: &[(usize, usize)], cap: u64) -> Dcg {
    let mut b = DcgBuilder::default();
    let m: Vec<MemId> = (0..n).map(|i| b.memory(&format!("m{i}"), "host", Bytes(cap))).collect();
    for i in 0..n {
        let j = (i + 1) % n;
        if i != j {
            b.channel(m[i], m[j], Seconds(1e-3), BytesPerSec(200e6 + 50e6 * i as f64));
            b.channel(m[j], m[i], Seconds(2e-3), BytesPerSec(100e6));
        }
    }
    for &(a, c) in chords {
        if a % n != c % n {
            b.channel(m[a % n], m[c % n], Seconds(5e-4), BytesPerSec(400e6));
        }
    }
    for (i, &k) in devs.iter().enumerate() {
        for j in 0..k {
            b.compute(&format!("m{i}.d{j}"), "cpu", &format!("class{}", i % 2), m[i]);
        }
    }
    b.build()
}

#[allow(clippy::too_many_arguments)]
fn run_case(
    sched: &str,
    n: usize,
    devs: Vec<usize>,
    chords: Vec<(usize, usize)>,
    sizes: Vec<u64>,
    rays: u32,
    seed: u64,
    horizon: f64,
) -> Result<Report, String> {
    let max_block = *sizes.iter().max().unwrap();
    // Room for every home block, two more blocks and the queues: forces eviction elsewhere.
    let homes: Vec<usize> = (0..sizes.len()).map(|i| (rng::hash(&[seed, i as u64]) % n as u64) as usize).collect();
    let home_bytes: Vec<u64> = (0..n).map(|m| sizes.iter().zip(&homes).filter(|(_, h)| **h == m).map(|(s, _)| *s).sum()).collect();
    let cap = home_bytes.iter().max().unwrap() + 2 * max_block + rays as u64 * RAY_BYTES * 4;
    let dcg = cluster(n, &devs, &chords, cap);
    let mut rt = Runtime::from_dcg(dcg);
    let home_ids: Vec<MemId> = homes.iter().map(|&h| MemId(h as u32)).collect();
    let w = ray_workload(&mut rt, &sizes, &home_ids, rays, seed);
    let mut opts = RunOptions { scheduler: sched.into(), validate: true, ..Default::default() };
    opts.sched.horizon = Seconds(horizon);
    let out = rt.run(&registry(&["cpu"]), &opts).map_err(|e| e.to_string())?;
    w.check()?;
    for (m, r) in out.report.memories.iter().enumerate() {
        if r.peak_bytes > r.capacity_bytes {
            return Err(format!("memory {m} peaked at {} over {}", r.peak_bytes, r.capacity_bytes));
        }
    }
    Ok(out.report)
}

/// Every scheduler this crate registers.
const SCHEDULERS: [&str; 7] = ["gmb", "budge", "heft", "navratil-loadanyonce", "navratil-loadonce", "round-robin", "random"];

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    /// Random clusters and ray streams: every planning round validates, every ray is
    /// processed exactly once, no memory goes over capacity — for each scheduler.
    #[test]
    fn random_streams_give_valid_schedules(
        n in 1usize..5,
        devs in prop::collection::vec(1usize..4, 4),
        chords in prop::collection::vec((0usize..4, 0usize..4), 0..4),
        sizes in prop::collection::vec(1_000_000u64..40_000_000, 2..9),
        rays in 50u32..400,
        seed in any::<u64>(),
        horizon in prop::sample::select(vec![0.005, 0.05, 2.0]),
    ) {
        for sched in SCHEDULERS {
            let r = run_case(sched, n, devs[..n].to_vec(), chords.clone(), sizes.clone(), rays, seed, horizon);
            prop_assert!(r.is_ok(), "{sched}: {}", r.unwrap_err());
        }
    }
}

#[test]
fn gmb_merges_queues_and_uses_every_device() {
    let r = run_case("gmb", 3, vec![2, 2, 2], vec![(0, 2)], vec![8_000_000; 6], 3000, 11, 0.05).unwrap();
    eprintln!("jobs {} merged {} transfers {} makespan {:.3} s rounds {}", r.jobs_run, r.jobs_merged, r.transfers, r.makespan_s, r.planning_rounds);
    assert!(r.jobs_merged > 0, "no queue was merged: {r:?}");
    assert!(r.devices.iter().all(|d| d.jobs > 0), "an idle device: {:?}", r.devices.iter().map(|d| d.jobs).collect::<Vec<_>>());
}

/// Kernels exist only for some backends: GMB never places a job elsewhere.
#[test]
fn gmb_never_places_a_job_without_a_kernel() {
    let mut b = DcgBuilder::default();
    let ram = b.memory("ram", "host", Bytes(1 << 32));
    let gpu = b.memory("gpu", "gpu", Bytes(1 << 32));
    b.channel(ram, gpu, Seconds(1e-5), BytesPerSec(10e9));
    b.channel(gpu, ram, Seconds(1e-5), BytesPerSec(10e9));
    for i in 0..3 {
        b.compute(&format!("cpu{i}"), "cpu", "core", ram);
    }
    b.compute("gpu0", "wgpu", "titan", gpu);
    let mut rt = Runtime::from_dcg(b.build());
    let w = ray_workload(&mut rt, &[4_000_000; 4], &[ram; 4], 500, 3);
    let out = rt.run(&registry(&["wgpu"]), &RunOptions { validate: true, ..Default::default() }).unwrap();
    w.check().unwrap();
    let jobs: Vec<(String, u64)> = out.report.devices.iter().map(|d| (d.name.clone(), d.jobs)).collect();
    assert!(jobs.iter().all(|(n, j)| (n == "gpu0") == (*j > 0)), "{jobs:?}");
}

/// StarPU issue 38: a job whose inputs cannot both fit is refused with a clear error.
#[test]
fn a_job_whose_inputs_cannot_fit_together_is_refused() {
    let mut b = DcgBuilder::default();
    let disk = b.memory("disk", "disk", Bytes(10 << 30));
    let ram = b.memory("ram", "host", Bytes(1 << 30));
    b.channel(disk, ram, Seconds(8e-3), BytesPerSec(130e6));
    b.compute("cpu", "cpu", "core", ram);
    let mut rt = Runtime::from_dcg(b.build());
    let class = rt.add_data_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
    let a = rt.add_data(DataInfo { name: "a".into(), class, size: Bytes(600 << 20), merge_key: 0, tag: None }, Arc::new(()), &[disk]);
    let c = rt.add_data(DataInfo { name: "c".into(), class, size: Bytes(600 << 20), merge_key: 0, tag: None }, Arc::new(()), &[disk]);
    let kind = rt.add_kind(JobKind {
        source: false,
        name: "pair".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-3), vec![]),
    });
    rt.submit(JobSpec { kind, inputs: vec![a, c], ..Default::default() });
    let err = rt.run(&registry(&["cpu"]), &RunOptions::default()).unwrap_err().to_string();
    assert!(err.contains("do not fit in the memory of any device"), "{err}");
}

/// Sec. 4.3: with a tiny horizon, fetch-free jobs that keep arriving win every round and a
/// job that needs a fetch starves until they stop. Aging serves it once it has waited.
/// (The paper's GMB: the batch rule, which would fetch the job's block while the route is
/// free, is off.)
#[test]
fn aging_ends_starvation_with_a_small_horizon() {
    fn gmb_starving(_: &kairos_runtime::sched::SchedOptions) -> Box<dyn Scheduler> {
        Box::new(Gmb::new(GmbConfig { horizon: Seconds(0.01), aging: Some(Seconds(1e9)), batch: 0.0, ..GmbConfig::default() }))
    }
    fn gmb_aging(_: &kairos_runtime::sched::SchedOptions) -> Box<dyn Scheduler> {
        Box::new(Gmb::new(GmbConfig { horizon: Seconds(0.01), aging: Some(Seconds(0.05)), batch: 0.0, ..GmbConfig::default() }))
    }
    let finish_of_remote = |name: &str, f: kairos_runtime::sched::SchedulerFactory| -> (f64, f64) {
        let mut b = DcgBuilder::default();
        let near = b.memory("near", "host", Bytes(1 << 32));
        let far = b.memory("far", "host", Bytes(1 << 32));
        b.channel(far, near, Seconds(1e-3), BytesPerSec(10e6));
        let d = b.compute("d", "cpu", "core", near);
        let mut rt = Runtime::from_dcg(b.build());
        let class = rt.add_data_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
        let local = rt.add_data(DataInfo { name: "local".into(), class, size: Bytes(1_000_000), merge_key: 0, tag: None }, Arc::new(()), &[near]);
        let remote = rt.add_data(DataInfo { name: "remote".into(), class, size: Bytes(5_000_000), merge_key: 0, tag: None }, Arc::new(()), &[far]);
        let left = Arc::new(std::sync::atomic::AtomicUsize::new(400));
        // Each local job spawns three more: the queue always holds young fetch-free jobs.
        let kind = rt.add_kind(JobKind {
            source: false,
            name: "work".into(),
            gathers: false,
            kernels: Kernels::host(Arc::new(move |ctx: &mut JobCtx| {
                for _ in 0..3 {
                    use std::sync::atomic::Ordering::Relaxed;
                    if ctx.input_ids[0] == local && left.fetch_update(Relaxed, Relaxed, |v| v.checked_sub(1)).is_ok() {
                        ctx.spawn(SpawnReq { kind: ctx.kind, inputs: vec![DataRef::Existing(local)], after: vec![], output_estimate: Bytes::ZERO });
                    }
                }
                Ok(())
            })),
            cost: ExecParams::linear(Seconds(5e-3), vec![0.0]),
        });
        let remote_job = rt.submit(JobSpec { kind, inputs: vec![remote], ..Default::default() });
        for _ in 0..10 {
            rt.submit(JobSpec { kind, inputs: vec![local], ..Default::default() });
        }
        let mut reg = registry(&["cpu"]);
        reg.add_scheduler("test", name, "", f).unwrap();
        let out = rt.run(&reg, &RunOptions { scheduler: name.into(), validate: true, ..Default::default() }).unwrap();
        let e = out.schedule.execs.iter().find(|e| e.jobs.contains(&remote_job)).unwrap();
        assert_eq!(e.device, d);
        (e.actual.unwrap().end.0, out.report.makespan_s)
    };
    let (starved, makespan) = finish_of_remote("starving", gmb_starving);
    assert!(starved >= makespan - 1e-9, "without aging the remote job should run last: {starved} of {makespan}");
    let (aged, makespan) = finish_of_remote("aging", gmb_aging);
    assert!(aged < 0.25 * makespan, "with aging the remote job should run early: {aged} of {makespan}");
}

/// GMB's choice: with one device and one fetch-free job and one that needs a fetch, the
/// fetch-free one goes first; between fetch-free jobs the coarser one goes first.
#[test]
fn gmb_prefers_fetch_free_then_coarse_work() {
    let mut b = DcgBuilder::default();
    let near = b.memory("near", "host", Bytes(1 << 32));
    let far = b.memory("far", "host", Bytes(1 << 32));
    b.channel(far, near, Seconds(1e-3), BytesPerSec(100e6));
    b.compute("d", "cpu", "core", near);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "b".into(), semantics: Semantics::Replicable, merge: None });
    let mk = |data: &mut DataTable, name: &str, size| data.add(DataInfo { name: name.into(), class, size: Bytes(size), merge_key: 0, tag: None });
    let small = mk(&mut data, "small", 1_000_000);
    let big = mk(&mut data, "big", 50_000_000);
    let remote = mk(&mut data, "remote", 50_000_000);
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-2), vec![1e-9]),
    }];
    let model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let mut sched = Schedule::new(&dcg);
    for (d, m) in [(small, near), (big, near), (remote, far)] {
        sched.place_initial(m, d, data.size(d), false, Seconds::ZERO).unwrap();
    }
    let mut jobs = kairos_runtime::job::JobTable::default();
    let jr = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![remote], ..Default::default() }, None, false, Seconds::ZERO);
    let js = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![small], ..Default::default() }, None, false, Seconds::ZERO);
    let jb = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![big], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(10.0), ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    let order: Vec<JobId> = sched.execs.iter().map(|e| e.jobs[0]).collect();
    assert_eq!(order, vec![jb, js, jr]);
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// One device by `near`; `remote` arrives from `far` after 0.5 s. Plans one round with
/// horizon `k` (and the batch rule off) over the jobs on the named blocks; returns the jobs
/// placed, in order.
fn plan_window(k: f64, with_near: bool) -> (Vec<JobId>, [JobId; 3]) {
    let mut b = DcgBuilder::default();
    let near = b.memory("near", "host", Bytes(1 << 32));
    let far = b.memory("far", "host", Bytes(1 << 32));
    b.channel(far, near, Seconds(1e-3), BytesPerSec(100e6));
    b.compute("d", "cpu", "core", near);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "b".into(), semantics: Semantics::Replicable, merge: None });
    let mk = |data: &mut DataTable, name: &str, size| data.add(DataInfo { name: name.into(), class, size: Bytes(size), merge_key: 0, tag: None });
    let small = mk(&mut data, "small", 1_000_000);
    let big = mk(&mut data, "big", 50_000_000);
    let remote = mk(&mut data, "remote", 50_000_000);
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-2), vec![1e-9]),
    }];
    let model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let mut sched = Schedule::new(&dcg);
    for (d, m) in [(small, near), (big, near), (remote, far)] {
        sched.place_initial(m, d, data.size(d), false, Seconds::ZERO).unwrap();
    }
    let mut jobs = kairos_runtime::job::JobTable::default();
    let mut submit = |x| jobs.submit(JobSpec { kind: KindId(0), inputs: vec![x], ..Default::default() }, None, false, Seconds::ZERO);
    let jr = submit(remote);
    let (js, jb) = if with_near { (submit(small), submit(big)) } else { (jr, jr) };
    let runnable = vec![vec![true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(k), batch: 0.0, ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    sched.validate(&dcg, &|_, _| true).unwrap();
    (sched.execs.iter().map(|e| e.jobs[0]).collect(), [jr, js, jb])
}

/// The batch rule: two blocks of 50 MB on `far`, each 0.5 s away; a job on `a` that runs
/// 1.06 s (worth its fetch) and, if `cheap`, one on `b` that runs 0.06 s (not), for one device
/// whose memory holds `room` bytes. Returns what one round with `batch` placed.
fn plan_batch(batch: f64, worth: bool, cheap: bool, room: u64) -> (Vec<JobId>, JobId, JobId) {
    let mut b = DcgBuilder::default();
    let near = b.memory("near", "host", Bytes(room));
    let far = b.memory("far", "host", Bytes(1 << 32));
    b.channel(far, near, Seconds(1e-3), BytesPerSec(100e6));
    b.compute("d", "cpu", "core", near);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "b".into(), semantics: Semantics::Replicable, merge: None });
    let a = data.add(DataInfo { name: "a".into(), class, size: Bytes(50_000_000), merge_key: 0, tag: None });
    let bb = data.add(DataInfo { name: "b".into(), class, size: Bytes(50_000_000), merge_key: 0, tag: None });
    let kind = |name: &str, per_byte: f64| JobKind {
        source: false,
        name: name.into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-2), vec![per_byte]),
    };
    let kinds = vec![kind("heavy", 2.1e-8), kind("light", 1e-9)];
    let model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let mut sched = Schedule::new(&dcg);
    for d in [a, bb] {
        sched.place_initial(far, d, data.size(d), false, Seconds::ZERO).unwrap();
    }
    let mut jobs = kairos_runtime::job::JobTable::default();
    let mut submit = |k: u16, x| jobs.submit(JobSpec { kind: KindId(k), inputs: vec![x], ..Default::default() }, None, false, Seconds::ZERO);
    let ja = if worth { submit(0, a) } else { JobId(u64::MAX) };
    let jb = if cheap { submit(1, bb) } else { JobId(u64::MAX) };
    // By kind, then by device: two kinds, one device.
    let runnable = vec![vec![true], vec![true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(10.0), batch, ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    sched.validate(&dcg, &|_, _| true).unwrap();
    (sched.execs.iter().map(|e| e.jobs[0]).collect(), ja, jb)
}

#[test]
fn gmb_holds_back_a_fetch_not_worth_it_while_the_route_is_busy() {
    // Room for one block: `b` could only come in by evicting, so its fetch would be paid again.
    let one = 90_000_000;
    let (placed, ja, _) = plan_batch(1.0, true, true, one);
    assert_eq!(placed, vec![ja], "the cheap job waits: the channel is fetching `a`, and its run is shorter than its fetch");
    let (placed, ja, jb) = plan_batch(0.0, true, true, one);
    assert_eq!(placed.len(), 2, "without the rule both are planned");
    assert!(placed.contains(&ja) && placed.contains(&jb));
    let (placed, _, jb) = plan_batch(1.0, false, true, one);
    assert_eq!(placed, vec![jb], "alone, with the route free, it is fetched anyway");
    // Room for both: `b` stays once fetched, for all the work to come, so it is not held back.
    let (placed, ja, jb) = plan_batch(1.0, true, true, 1 << 32);
    assert_eq!(placed.len(), 2, "a block that fits beside the others is fetched at once");
    assert!(placed.contains(&ja) && placed.contains(&jb));
}

#[test]
fn gmb_plans_no_job_that_starts_past_the_window_while_others_fit_it() {
    let (placed, [jr, js, jb]) = plan_window(0.1, true);
    assert_eq!(placed, vec![jb, js], "the remote job's input arrives at 0.5 s, past now + k = 0.1 s");
    let (placed, _) = plan_window(10.0, true);
    assert_eq!(placed, vec![jb, js, jr], "within a 10 s window it is planned");
    let (placed, [jr, ..]) = plan_window(0.1, false);
    assert_eq!(placed, vec![jr], "a round that would place nothing places it anyway");
}

/// Found by `random_streams_give_valid_schedules`: a multi-hop route whose room had moved.
#[test]
fn regression_room_on_the_way() {
    run_case(
        "gmb",
        4,
        vec![3, 3, 2, 1],
        vec![(1, 3), (0, 2)],
        vec![13235140, 30582317, 12152600, 31609903, 28689926, 6256833],
        285,
        874514413456319355,
        0.05,
    )
    .unwrap();
}

/// A kind that adds one to its movable (or anchored) `u64` input in place.
fn add_one() -> JobKind {
    JobKind {
        source: false,
        name: "add".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|ctx: &mut JobCtx| {
            let v = *ctx.input::<u64>(0);
            ctx.replace(0, Arc::new(v + 1));
            Ok(())
        })),
        cost: ExecParams::linear(Seconds(1e-3), vec![0.0]),
    }
}

/// A movable block has one owner at a time: jobs that update it in place are serialised,
/// even with idle devices beside them, and on whatever memory they run.
#[test]
fn jobs_updating_a_movable_block_take_turns() {
    for sched in SCHEDULERS {
        let mut b = DcgBuilder::default();
        let m0 = b.memory("m0", "host", Bytes(1 << 30));
        let m1 = b.memory("m1", "host", Bytes(1 << 30));
        b.channel(m0, m1, Seconds(1e-4), BytesPerSec(1e9));
        b.channel(m1, m0, Seconds(1e-4), BytesPerSec(1e9));
        for i in 0..3 {
            b.compute(&format!("a{i}"), "cpu", "core", m0);
            b.compute(&format!("b{i}"), "cpu", "core", m1);
        }
        let mut rt = Runtime::from_dcg(b.build());
        let class = rt.add_data_class(DataClass { name: "counter".into(), semantics: Semantics::Movable, merge: None });
        let counter = rt.add_data(DataInfo { name: "counter".into(), class, size: Bytes(8), merge_key: 0, tag: None }, Arc::new(0u64), &[m0]);
        let kind = rt.add_kind(add_one());
        for _ in 0..50 {
            rt.submit(JobSpec { kind, inputs: vec![counter], ..Default::default() });
        }
        let out = rt.run(&registry(&["cpu"]), &RunOptions { scheduler: sched.into(), validate: true, ..Default::default() }).unwrap();
        let v = *out.payload(counter).unwrap().downcast_ref::<u64>().unwrap();
        assert_eq!(v, 50, "{sched}: lost updates");
        assert_eq!(out.holders(counter).len(), 1, "{sched}: a movable block in two places");
    }
}

/// Anchored blocks (per-node framebuffers) stay where they are: every scheduler runs the jobs
/// that update one in its memory, however busy that memory's devices; only a kind that
/// gathers may bring anchored blocks together.
#[test]
fn anchored_blocks_stay_and_only_gathering_jobs_move_them() {
    for sched in SCHEDULERS {
        let mut b = DcgBuilder::default();
        let m0 = b.memory("m0", "host", Bytes(1 << 30));
        let m1 = b.memory("m1", "host", Bytes(1 << 30));
        b.channel(m0, m1, Seconds(1e-4), BytesPerSec(1e9));
        b.channel(m1, m0, Seconds(1e-4), BytesPerSec(1e9));
        b.compute("a0", "cpu", "core", m0);
        for i in 0..3 {
            b.compute(&format!("b{i}"), "cpu", "core", m1);
        }
        let mut rt = Runtime::from_dcg(b.build());
        let class = rt.add_data_class(DataClass { name: "film".into(), semantics: Semantics::Anchored, merge: None });
        let info = |n: &str| DataInfo { name: n.into(), class, size: Bytes(8), merge_key: 0, tag: None };
        let here = rt.add_data(info("film0"), Arc::new(0u64), &[m0]);
        let there = rt.add_data(info("film1"), Arc::new(100u64), &[m1]);
        let add = rt.add_kind(add_one());
        let sum = rt.add_kind(JobKind {
            source: false,
            name: "sum".into(),
            gathers: true,
            kernels: Kernels::host(Arc::new(|ctx: &mut JobCtx| {
                let v = *ctx.input::<u64>(0) + *ctx.input::<u64>(1);
                ctx.replace(0, Arc::new(v));
                Ok(())
            })),
            cost: ExecParams::linear(Seconds(1e-3), vec![0.0, 0.0]),
        });
        let mut last = Vec::new();
        for _ in 0..30 {
            last = vec![rt.submit(JobSpec { kind: add, inputs: vec![here], ..Default::default() })];
        }
        let done = rt.submit(JobSpec { kind: sum, inputs: vec![here, there], after: last, ..Default::default() });
        let out = rt.run(&registry(&["cpu"]), &RunOptions { scheduler: sched.into(), validate: true, ..Default::default() }).unwrap();
        let jobs: Vec<(String, u64)> = out.report.devices.iter().map(|d| (d.name.clone(), d.jobs)).collect();
        // The 30 updates of film0 ran on a0, the only device of m0, though b0..b2 sat idle.
        assert!(jobs.iter().find(|(n, _)| n == "a0").unwrap().1 >= 30, "{sched}: {jobs:?}");
        let total = *out.payload(here).unwrap().downcast_ref::<u64>().unwrap();
        assert_eq!(total, 130, "{sched}: the gathering job saw both films ({done:?})");
    }
}

/// A CPU thread on `ram` beside a GPU on `vram` (`vram` bytes) behind PCIe, one kind of
/// job over one input at 0.1 ms + 100 ns a byte on the CPU and `gpu` on the GPU, and a data
/// class of movable queues.
fn cpu_beside_gpu(vram: u64, gpu: ExecParams) -> (Dcg, DataTable, DataClassId, Vec<JobKind>, TimingModel) {
    let mut b = DcgBuilder::default();
    let ram = b.memory("ram", "host", Bytes(1 << 34));
    let vram = b.memory("vram", "gpu", Bytes(vram));
    b.channel(ram, vram, Seconds(1e-5), BytesPerSec(10e9));
    b.compute("cpu", "cpu", "core", ram);
    b.compute("gpu", "cpu", "titan", vram);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "q".into(), semantics: Semantics::Movable, merge: None });
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-4), vec![1e-7]),
    }];
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    model.set_exec(dcg.class_id("titan").unwrap(), KindId(0), gpu);
    (dcg, data, class, kinds, model)
}

/// A slow CPU thread free now and a GPU (50× faster, behind PCIe) busy for a while: the job
/// GMB chooses for the CPU runs on the GPU, which finishes it first; GMB as the paper writes
/// it (`finish_guard` off) gives it to the first free device.
fn plan_cpu_and_gpu(finish_guard: bool, gpu_busy: f64) -> (String, Seconds) {
    let gmb = Gmb::new(GmbConfig { horizon: Seconds(10.0), batch: 0.0, finish_guard, ..GmbConfig::default() });
    plan_cpu_and_gpu_with(Box::new(gmb), gpu_busy).expect("the job was planned")
}

/// As [`plan_cpu_and_gpu`], planned by `scheduler`: where the job went and when it ends, or
/// `None` if this round left it queued.
fn plan_cpu_and_gpu_with(scheduler: Box<dyn Scheduler>, gpu_busy: f64) -> Option<(String, Seconds)> {
    plan_cpu_and_gpu_n(scheduler, gpu_busy, 1).into_iter().next().map(|(_, on, end)| (on, end))
}

/// As [`plan_cpu_and_gpu_with`], with `n` such jobs queued, each with its own 10 MB queue, in
/// the order of their priority: the planned ones as (index, device, end).
fn plan_cpu_and_gpu_n(mut scheduler: Box<dyn Scheduler>, gpu_busy: f64, n: usize) -> Vec<(usize, String, Seconds)> {
    let (dcg, mut data, class, kinds, model) = cpu_beside_gpu(1 << 34, ExecParams::linear(Seconds(1e-4), vec![2e-9]));
    let (ram, vram) = (MemId(0), MemId(1));
    let qs: Vec<DataId> =
        (0..n).map(|i| data.add(DataInfo { name: format!("q{i}"), class, size: Bytes(10_000_000), merge_key: i as u64, tag: None })).collect();
    // The GPU's earlier work takes `gpu_busy` seconds there (the titan's model above).
    let busy_bytes = ((gpu_busy - 1e-4) / 2e-9) as u64;
    let busy = data.add(DataInfo { name: "busy".into(), class, size: Bytes(busy_bytes), merge_key: 0, tag: None });
    let mut sched = Schedule::new(&dcg);
    for &q in &qs {
        sched.place_initial(ram, q, data.size(q), false, Seconds::ZERO).unwrap();
    }
    sched.place_initial(vram, busy, data.size(busy), false, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let warm = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![busy], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true, true]];
    {
        let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
        ctx.place(warm, DevId(1), kairos_runtime::route::RoutePolicy::Sdc).unwrap();
    }
    let js: Vec<JobId> =
        qs.iter().map(|&q| jobs.submit(JobSpec { kind: KindId(0), inputs: vec![q], ..Default::default() }, None, false, Seconds::ZERO)).collect();
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    scheduler.plan(&mut ctx).unwrap();
    js.iter()
        .enumerate()
        .filter_map(|(i, &j)| sched.execs.iter().find(|e| e.jobs[0] == j).map(|e| (i, dcg.compute(e.device).name.clone(), e.at.end)))
        .collect()
}

#[test]
fn gmb_places_the_chosen_job_where_it_finishes_first() {
    // The CPU needs 1 s; the GPU, busy 0.1 s more, finishes by about 0.12 s.
    let (on, end) = plan_cpu_and_gpu(true, 0.1);
    assert_eq!(on, "gpu", "finishes at {end:?}");
    assert_eq!(plan_cpu_and_gpu(false, 0.1).0, "cpu", "the paper's GMB: the first free device takes it");
    // Busy for 5 s, the GPU would finish later than the CPU: the CPU keeps it.
    assert_eq!(plan_cpu_and_gpu(true, 5.0).0, "cpu");
}

#[test]
fn gmb_leaves_a_job_queued_for_a_busy_device_that_finishes_it_first() {
    let gmb = |horizon: f64| Box::new(Gmb::new(GmbConfig { horizon: Seconds(horizon), batch: 0.0, ..GmbConfig::default() }));
    // The GPU is planned 0.1 s ahead, past the 0.05 s window, and still finishes the job by
    // about 0.12 s where the free CPU needs 1 s: the CPU stays idle and the job waits.
    assert_eq!(plan_cpu_and_gpu_with(gmb(0.05), 0.1), None);
    assert_eq!(plan_cpu_and_gpu_with(gmb(0.5), 0.1).map(|p| p.0).as_deref(), Some("gpu"));
    // Busy for 5 s, the GPU would finish later than the CPU: the CPU takes it now.
    assert_eq!(plan_cpu_and_gpu_with(gmb(0.05), 5.0).map(|p| p.0).as_deref(), Some("cpu"));
}

#[test]
fn gmb_gives_a_free_cpu_the_job_that_would_wait_longer_for_the_gpu() {
    // The GPU is planned 0.1 s ahead, past the 0.05 s window; each job takes it 0.02 s, and
    // the free CPU 1 s. Each job left queued for the GPU is owed its time there, so once the
    // GPU would finish the next only after the CPU could, the CPU takes that one.
    let gmb = Box::new(Gmb::new(GmbConfig { horizon: Seconds(0.05), batch: 0.0, ..GmbConfig::default() }));
    let placed = plan_cpu_and_gpu_n(gmb, 0.1, 60);
    assert_eq!(placed.len(), 1, "one job for the CPU, the rest wait for the GPU: {placed:?}");
    let (i, on, _) = &placed[0];
    assert_eq!(on, "cpu");
    // 0.1 s + 0.02 s for each job ahead of it (give or take its fetch) passes 1 s after ~45.
    assert!((40..50).contains(i), "the CPU took job {i}, the first whose GPU finish is past its own");
}

#[test]
fn heft_waits_for_the_device_that_finishes_first_when_it_is_past_the_horizon() {
    // The GPU is planned 0.1 s ahead, past HEFT's 0.05 s window, and still finishes the job
    // by about 0.12 s where the free CPU needs 1 s: the job waits for a later round.
    assert_eq!(plan_cpu_and_gpu_with(Box::new(Heft::new(Seconds(0.05))), 0.1), None);
    // Inside the window the GPU takes it.
    assert_eq!(plan_cpu_and_gpu_with(Box::new(Heft::new(Seconds(0.5))), 0.1).map(|p| p.0).as_deref(), Some("gpu"));
    // Busy for 5 s, the GPU would finish later than the CPU: the CPU takes it now.
    assert_eq!(plan_cpu_and_gpu_with(Box::new(Heft::new(Seconds(0.05))), 5.0).map(|p| p.0).as_deref(), Some("cpu"));
}

/// Node `a`: a CPU thread free now beside a GPU planned busy for 1 s; node `b`: a CPU thread
/// free now, 50 ms away. A job whose tile is on `a`, `source` or not, chosen for `a`'s CPU
/// (10 ms there). Returns the device it was planned on.
fn plan_new_work(source: bool) -> String {
    let mut b = DcgBuilder::default();
    let (na, nb) = (b.node("a"), b.node("b"));
    let ram_a = b.memory_at(na, "a.ram", "host", Bytes(1 << 34));
    let vram_a = b.memory_at(na, "a.vram", "gpu", Bytes(1 << 34));
    let ram_b = b.memory_at(nb, "b.ram", "host", Bytes(1 << 34));
    b.channel(ram_a, vram_a, Seconds(1e-5), BytesPerSec(10e9));
    b.channel(ram_a, ram_b, Seconds(5e-2), BytesPerSec(100e6));
    b.channel(ram_b, ram_a, Seconds(5e-2), BytesPerSec(100e6));
    b.compute("a.cpu", "cpu", "core", ram_a);
    b.compute("a.gpu", "cpu", "titan", vram_a);
    b.compute("b.cpu", "cpu", "core", ram_b);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "t".into(), semantics: Semantics::Movable, merge: None });
    let tile = data.add(DataInfo { name: "tile".into(), class, size: Bytes(1000), merge_key: 0, tag: None });
    let busy = data.add(DataInfo { name: "busy".into(), class, size: Bytes(1_000_000_000), merge_key: 0, tag: None });
    let kind = |name: &str, source: bool| JobKind {
        source,
        name: name.into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-2), vec![0.0]),
    };
    let kinds = vec![kind("new", source), kind("busy", false)];
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let (core, titan) = (dcg.class_id("core").unwrap(), dcg.class_id("titan").unwrap());
    model.set_exec(core, KindId(0), ExecParams::linear(Seconds(1e-2), vec![0.0]));
    model.set_exec(titan, KindId(0), ExecParams::linear(Seconds(2e-4), vec![0.0]));
    model.set_exec(titan, KindId(1), ExecParams::linear(Seconds(0.0), vec![1e-9]));
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(ram_a, tile, data.size(tile), false, Seconds::ZERO).unwrap();
    sched.place_initial(vram_a, busy, data.size(busy), false, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let warm = jobs.submit(JobSpec { kind: KindId(1), inputs: vec![busy], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true; 3], vec![true; 3]];
    {
        let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
        ctx.place(warm, DevId(1), kairos_runtime::route::RoutePolicy::Sdc).unwrap();
    }
    let j = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![tile], ..Default::default() }, None, false, Seconds::ZERO);
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(10.0), batch: 0.0, ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    let e = sched.execs.iter().find(|e| e.jobs[0] == j).expect("the job was planned");
    dcg.compute(e.device).name.clone()
}

#[test]
fn new_work_goes_to_the_node_with_room_for_it() {
    assert_eq!(plan_new_work(false), "a.cpu", "an ordinary job runs where it finishes first");
    // A source job's work stays on its node: `a` is busy for about a second by its GPU.
    assert_eq!(plan_new_work(true), "b.cpu", "new work goes to the idle node");
}

/// One GMB planning two rounds, the model's channel to the GPU slow (100 s) in the first and
/// fast in the second: what it keeps between rounds must follow the model, so the second
/// round's job runs on the GPU (busy 0.5 s, then 20 ms) rather than the CPU (1 s).
#[test]
fn gmb_plans_with_the_channels_the_model_has_now() {
    let mut b = DcgBuilder::default();
    let ram = b.memory("ram", "host", Bytes(1 << 34));
    let vram = b.memory("vram", "gpu", Bytes(1 << 34));
    let c = b.channel(ram, vram, Seconds(100.0), BytesPerSec(10e9));
    b.compute("cpu", "cpu", "core", ram);
    b.compute("gpu", "cpu", "titan", vram);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "q".into(), semantics: Semantics::Movable, merge: None });
    let q = data.add(DataInfo { name: "q".into(), class, size: Bytes(10_000_000), merge_key: 0, tag: None });
    let busy = data.add(DataInfo { name: "busy".into(), class, size: Bytes(250_000_000), merge_key: 0, tag: None });
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(0.0), vec![1e-7]),
    }];
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let titan = dcg.class_id("titan").unwrap();
    model.set_exec(titan, KindId(0), ExecParams::linear(Seconds(0.0), vec![2e-9]));
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(ram, q, data.size(q), false, Seconds::ZERO).unwrap();
    sched.place_initial(vram, busy, data.size(busy), false, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let warm = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![busy], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true, true]];
    let mut gmb = Gmb::new(GmbConfig { horizon: Seconds(10.0), batch: 0.0, ..GmbConfig::default() });
    {
        let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
        ctx.place(warm, DevId(1), kairos_runtime::route::RoutePolicy::Sdc).unwrap();
        gmb.plan(&mut ctx).unwrap();
    }
    model.set_channel(c, ChannelParams { latency: Seconds(1e-5), bandwidth: BytesPerSec(10e9) });
    let j = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![q], ..Default::default() }, None, false, Seconds::ZERO);
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    gmb.plan(&mut ctx).unwrap();
    let e = sched.execs.iter().find(|e| e.jobs[0] == j).expect("the job was planned");
    assert_eq!(dcg.compute(e.device).name, "gpu", "planned to end at {:?}", e.at.end);
}

/// The default scheduler's makespan on `cluster(n, devs, chords)` plus, when `spoke` is set,
/// one more node: a memory joined both ways to `m0` with that many devices (class `spoke`).
/// Blocks stay where the base cluster has them; planning is free (`sched_time_scale = 0`).
fn makespan_with(n: usize, devs: &[usize], chords: &[(usize, usize)], spoke: Option<usize>, sizes: &[u64], rays: u32, seed: u64) -> f64 {
    run_with(n, devs, chords, spoke, sizes, rays, seed, &registry(&["cpu"]), "gmb").makespan_s
}

#[allow(clippy::too_many_arguments)]
fn run_with(
    n: usize,
    devs: &[usize],
    chords: &[(usize, usize)],
    spoke: Option<usize>,
    sizes: &[u64],
    rays: u32,
    seed: u64,
    reg: &Registry,
    scheduler: &str,
) -> kairos_runtime::Report {
    let max_block = *sizes.iter().max().unwrap();
    let homes: Vec<usize> = (0..sizes.len()).map(|i| (rng::hash(&[seed, i as u64]) % n as u64) as usize).collect();
    let home_bytes: Vec<u64> = (0..n).map(|m| sizes.iter().zip(&homes).filter(|(_, h)| **h == m).map(|(s, _)| *s).sum()).collect();
    let cap = home_bytes.iter().max().unwrap() + 2 * max_block + rays as u64 * RAY_BYTES * 4;
    let base = cluster(n, devs, chords, cap);
    let dcg = match spoke {
        None => base,
        Some(k) => {
            let mut b = DcgBuilder::default();
            let m: Vec<MemId> = base.memories().iter().map(|x| b.memory(&x.name, "host", x.capacity)).collect();
            for c in base.channels() {
                b.channel(c.from, c.to, c.params.latency, c.params.bandwidth);
            }
            for d in base.computes() {
                b.compute(&d.name, "cpu", base.class_name(d.class), d.memory);
            }
            let extra = b.memory("spoke", "host", Bytes(cap));
            b.channel(m[0], extra, Seconds(1e-3), BytesPerSec(150e6));
            b.channel(extra, m[0], Seconds(1e-3), BytesPerSec(150e6));
            for j in 0..k {
                b.compute(&format!("spoke.d{j}"), "cpu", "spoke", extra);
            }
            b.build()
        }
    };
    let mut rt = Runtime::from_dcg(dcg);
    let home_ids: Vec<MemId> = homes.iter().map(|&h| MemId(h as u32)).collect();
    let w = ray_workload(&mut rt, sizes, &home_ids, rays, seed);
    let opts = RunOptions { validate: true, sched_time_scale: 0.0, scheduler: scheduler.into(), ..Default::default() };
    let out = rt.run(reg, &opts).expect("the run completes");
    w.check().expect("every ray processed once");
    out.report
}

/// Devices that a round leaves without work do not call for the next one, even when that
/// round planned every queued job: new work then waits for a device that runs dry, and
/// merges meanwhile, as it would without them. Before, every job spawned called for a round
/// that the idle node declined and that planned the new job alone (4.0 -> 8.4 ms here).
#[test]
fn a_node_that_takes_no_work_does_not_slow_the_others() {
    let sizes = [1_000_000, 1_000_000];
    let alone = makespan_with(1, &[1], &[], None, &sizes, 3000, 201);
    let beside = makespan_with(1, &[1], &[], Some(2), &sizes, 3000, 201);
    assert!(beside <= alone * 1.05, "a node of 2 idle devices more: makespan {alone:.4} -> {beside:.4} s");
}

/// New rays for a block join a planned, unstarted job for it where merging pays
/// (`GmbConfig::merge_planned`, the executor's `merge_pays`): a job of their own would pay
/// its setup again. On random clusters and ray streams, against the same scheduler without
/// the rule: fewer jobs run, and the makespans add up to less (the figures are printed:
/// `cargo test --release -p kairos-runtime --test gmb new_work -- --nocapture`).
#[test]
fn new_work_joins_a_planned_job_that_no_device_could_start_sooner() {
    let mut reg = registry(&["cpu"]);
    reg.add_scheduler("test", "gmb-queue-only", "gmb merging only into queued jobs", |o| {
        Box::new(Gmb::new(GmbConfig { horizon: o.horizon, batch: o.batch, merge_planned: false, ..GmbConfig::default() }))
    })
    .unwrap();
    let mut s = 12345u64;
    let mut next = |m: u64| rng::splitmix64(&mut s) % m;
    let (mut with, mut without, mut jobs_with, mut jobs_without) = (0.0, 0.0, 0, 0);
    for _ in 0..12 {
        let n = 1 + next(4) as usize;
        let devs: Vec<usize> = (0..n).map(|_| 1 + next(3) as usize).collect();
        let sizes: Vec<u64> = (0..2 + next(7)).map(|_| 1_000_000 + next(39_000_000)).collect();
        let (rays, seed) = (3000 + next(5000) as u32, next(u64::MAX));
        let a = run_with(n, &devs, &[], None, &sizes, rays, seed, &reg, "gmb");
        let b = run_with(n, &devs, &[], None, &sizes, rays, seed, &reg, "gmb-queue-only");
        (with, without) = (with + a.makespan_s, without + b.makespan_s);
        (jobs_with, jobs_without) = (jobs_with + a.jobs_run, jobs_without + b.jobs_run);
    }
    eprintln!("12 cases: {jobs_with} jobs and {with:.4} s of makespan with the rule, {jobs_without} and {without:.4} s without");
    assert!(jobs_with < jobs_without, "jobs run: {jobs_with} with the rule, {jobs_without} without");
    assert!(with < without * 0.95, "makespans in all: {with:.4} s with the rule, {without:.4} s without");
}

/// Found by HEFT at 128 streaming clients: a route cached before the job's resident input was
/// pinned planned to make room by evicting that input.
#[test]
fn a_cached_route_does_not_evict_the_input_the_job_pins() {
    let mut b = DcgBuilder::default();
    let (a_size, c_size, q_size) = (1_000_000u64, 100u64, 1_000_000u64);
    // Room for `q` only by evicting `a`: `c` stays.
    let near = b.memory("near", "host", Bytes(a_size + q_size + c_size / 2));
    let far = b.memory("far", "host", Bytes(1 << 32));
    b.channel(far, near, Seconds(1e-3), BytesPerSec(100e6));
    let d = b.compute("d", "cpu", "core", near);
    let dcg = b.build();
    let mut data = DataTable::default();
    let class = data.add_class(DataClass { name: "b".into(), semantics: Semantics::Replicable, merge: None });
    let add = |data: &mut DataTable, name: &str, size| data.add(DataInfo { name: name.into(), class, size: Bytes(size), merge_key: 0, tag: None });
    let (a, c, q) = (add(&mut data, "a", a_size), add(&mut data, "c", c_size), add(&mut data, "q", q_size));
    let kinds = vec![JobKind {
        source: false,
        name: "k".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-3), vec![1e-9, 1e-9]),
    }];
    let model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    let mut sched = Schedule::new(&dcg);
    for (m, x, evictable) in [(near, a, true), (near, c, false), (far, q, true)] {
        sched.place_initial(m, x, data.size(x), evictable, Seconds::ZERO).unwrap();
    }
    let mut jobs = kairos_runtime::job::JobTable::default();
    let j = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![a, q], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    // What a scheduler asks before it places: this caches `q`'s route into `near`.
    assert!(ctx.inputs_arrival(j, near, RoutePolicy::Direct).is_some());
    let placed = ctx.place(j, d, RoutePolicy::Direct);
    assert!(matches!(placed, Err(PlaceError::Unreachable { .. })), "no room for `q` beside the pinned `a`: {placed:?}");
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// Found by HEFT at 2 nodes and 128 clients ("the run stalled"): where the device that
/// finishes a job first has no room for it now, the next earliest finish takes it.
#[test]
fn heft_places_a_job_on_the_next_device_where_the_first_has_no_room() {
    // Room for the queue beside data that cannot be evicted, but not for its output too.
    let (dcg, mut data, class, kinds, model) = cpu_beside_gpu(25_000_000, ExecParams::linear(Seconds(1e-4), vec![2e-9]));
    let (ram, vram) = (MemId(0), MemId(1));
    let q = data.add(DataInfo { name: "q".into(), class, size: Bytes(10_000_000), merge_key: 0, tag: None });
    let held = data.add(DataInfo { name: "held".into(), class, size: Bytes(10_000_000), merge_key: 1, tag: None });
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(ram, q, data.size(q), false, Seconds::ZERO).unwrap();
    sched.place_initial(vram, held, data.size(held), false, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let j = jobs.submit(
        JobSpec { kind: KindId(0), inputs: vec![q], output_estimate: Bytes(10_000_000), ..Default::default() },
        None,
        false,
        Seconds::ZERO,
    );
    let runnable = vec![vec![true, true]];
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Heft::new(Seconds(10.0)).plan(&mut ctx).unwrap();
    let e = sched.execs.iter().find(|e| e.jobs[0] == j).expect("the job was planned");
    assert_eq!(dcg.compute(e.device).name, "cpu");
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// A GPU planned 0.1 s ahead whose memory is full of its queued work (data that cannot be
/// evicted, only consumed), and a free CPU thread 50× slower: the job GMB chose for the CPU
/// waits for the GPU, which finishes it first once its work is done, rather than taking the
/// CPU for 2 s (found at 128 clients: camera-ray queues of 0.3–1.2 GB on CPU threads).
#[test]
fn gmb_waits_for_a_busy_gpu_that_has_no_room_for_the_job_yet() {
    // 10 MB of earlier work keeps the GPU 0.1 s.
    let (dcg, mut data, class, kinds, model) = cpu_beside_gpu(25_000_000, ExecParams::linear(Seconds(0.0), vec![1e-8]));
    let (ram, vram) = (MemId(0), MemId(1));
    let q = data.add(DataInfo { name: "q".into(), class, size: Bytes(20_000_000), merge_key: 0, tag: None });
    let busy = data.add(DataInfo { name: "busy".into(), class, size: Bytes(10_000_000), merge_key: 1, tag: None });
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(ram, q, data.size(q), false, Seconds::ZERO).unwrap();
    sched.place_initial(vram, busy, data.size(busy), false, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let warm = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![busy], ..Default::default() }, None, false, Seconds::ZERO);
    let runnable = vec![vec![true, true]];
    {
        let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
        ctx.place(warm, DevId(1), kairos_runtime::route::RoutePolicy::Sdc).unwrap();
    }
    let j = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![q], ..Default::default() }, None, false, Seconds::ZERO);
    let mut ctx = PlanCtx::new(Seconds::ZERO, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
    Gmb::new(GmbConfig { horizon: Seconds(0.5), batch: 0.0, ..GmbConfig::default() }).plan(&mut ctx).unwrap();
    let on = sched.execs.iter().find(|e| e.jobs[0] == j).map(|e| dcg.compute(e.device).name.clone());
    assert_eq!(on, None, "the job waits for the GPU");
    sched.validate(&dcg, &|_, _| true).unwrap();
}

/// Rent or buy (`GmbConfig::replicate`): node `b` holds the rays, node `a` the block and the
/// fast device, so each round's job moves its 4 kB of rays to `a` (1.4 ms on an idle link).
/// Once those moves have taken as long as moving the 30 kB block would (4 ms), a copy of the
/// block is planned into `b`'s memory, and not before; without the rule, never. Rounds come
/// `gap` seconds apart: with no gap each round's rays queue behind the last ones on the link
/// and pay for that wait too. Returns the round (1-based) after which `b` has the block.
fn rounds_until_replicated(replicate: bool, gap: f64) -> Option<usize> {
    let mut b = DcgBuilder::default();
    let (na, nb) = (b.node("a"), b.node("b"));
    let ram_a = b.memory_at(na, "a.ram", "host", Bytes(1 << 30));
    let ram_b = b.memory_at(nb, "b.ram", "host", Bytes(1 << 30));
    b.channel(ram_a, ram_b, Seconds(1e-3), BytesPerSec(10e6));
    b.channel(ram_b, ram_a, Seconds(1e-3), BytesPerSec(10e6));
    b.compute("a.gpu", "cpu", "fast", ram_a);
    b.compute("b.cpu", "cpu", "slow", ram_b);
    let dcg = b.build();
    let mut data = DataTable::default();
    let blocks = data.add_class(DataClass { name: "block".into(), semantics: Semantics::Replicable, merge: None });
    let rays = data.add_class(DataClass { name: "rays".into(), semantics: Semantics::Movable, merge: None });
    let block = data.add(DataInfo { name: "block".into(), class: blocks, size: Bytes(30_000), merge_key: 0, tag: None });
    let kinds = vec![JobKind {
        source: false,
        name: "trace".into(),
        gathers: false,
        kernels: Kernels::host(Arc::new(|_| Ok(()))),
        cost: ExecParams::linear(Seconds(1e-3), vec![0.0, 0.0]),
    }];
    let mut model = TimingModel::new(&dcg, kinds.iter().map(|k| k.cost.clone()).collect());
    model.set_exec(dcg.class_id("fast").unwrap(), KindId(0), ExecParams::linear(Seconds(1e-3), vec![0.0, 0.0]));
    model.set_exec(dcg.class_id("slow").unwrap(), KindId(0), ExecParams::linear(Seconds(10.0), vec![0.0, 0.0]));
    let mut sched = Schedule::new(&dcg);
    sched.place_initial(ram_a, block, data.size(block), true, Seconds::ZERO).unwrap();
    let mut jobs = kairos_runtime::job::JobTable::default();
    let runnable = vec![vec![true; 2]];
    let mut gmb = Gmb::new(GmbConfig { horizon: Seconds(100.0), batch: 0.0, replicate, ..GmbConfig::default() });
    for round in 1..=5 {
        let q = data.add(DataInfo { name: format!("rays{round}"), class: rays, size: Bytes(4_000), merge_key: 0, tag: None });
        sched.place_initial(ram_b, q, data.size(q), false, Seconds::ZERO).unwrap();
        let j = jobs.submit(JobSpec { kind: KindId(0), inputs: vec![block, q], ..Default::default() }, None, false, Seconds::ZERO);
        let now = Seconds(gap * round as f64);
        let mut ctx = PlanCtx::new(now, &dcg, &model, &kinds, &data, &mut jobs, &mut sched, &runnable);
        gmb.plan(&mut ctx).unwrap();
        let e = sched.execs.iter().find(|e| e.jobs[0] == j).expect("the job was planned");
        assert_eq!(dcg.compute(e.device).name, "a.gpu", "round {round}: the rays go to the block");
        if sched.ready_in(block, ram_b).is_some() {
            return Some(round);
        }
    }
    None
}

#[test]
fn a_block_whose_work_has_paid_its_move_is_copied_to_that_work() {
    assert_eq!(rounds_until_replicated(true, 1.0), Some(3), "three moves of 1.4 ms pay for the block's 4 ms");
    assert_eq!(rounds_until_replicated(true, 0.0), Some(2), "queued behind the first, the second move takes 2.8 ms");
    assert_eq!(rounds_until_replicated(false, 0.0), None, "without the rule the block stays where it is");
}
