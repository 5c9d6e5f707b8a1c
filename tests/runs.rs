//! Whole runs on real backends (CPU workers, memcpy channels) and on the virtual clock:
//! the same work is done exactly once whatever the clock, scheduler or device set.

use kairos_runtime::testing::{Workload, ray_workload};
use kairos_runtime::*;
use kairos_tests::cluster;

fn setup(spec: &str, blocks: usize, rays: u32) -> (Runtime, Workload) {
    let reg = kairos_pathtracer::registry();
    let spec = ClusterSpec::load(&cluster(spec), &reg).unwrap();
    let mut rt = Runtime::new(&spec);
    let home = rt.dcg().holders("scene")[0];
    let sizes: Vec<u64> = (0..blocks).map(|i| 2_000_000 + 300_000 * i as u64).collect();
    let w = ray_workload(&mut rt, &sizes, &vec![home; blocks], rays, 42);
    (rt, w)
}

fn run(spec: &str, clock: ClockKind, sched: &str) -> Report {
    let (rt, w) = setup(spec, 6, 2000);
    let opts = RunOptions { clock, scheduler: sched.into(), validate: true, ..Default::default() };
    let out = rt.run(&kairos_pathtracer::registry(), &opts).unwrap_or_else(|e| panic!("{spec} {clock:?} {sched}: {e}"));
    w.check().unwrap_or_else(|e| panic!("{spec} {clock:?} {sched}: {e}"));
    out.report
}

#[test]
fn real_clock_on_cpu_workers() {
    for spec in ["single-core.toml", "workstation.toml"] {
        for sched in ["gmb", "round-robin"] {
            let r = run(spec, ClockKind::Real, sched);
            assert_eq!(r.clock, "real");
            assert!(r.jobs_run > 0 && r.makespan_s > 0.0);
        }
    }
}

#[test]
fn real_clock_with_transfers_between_memories() {
    for sched in ["gmb", "random"] {
        let r = run("two-memories.toml", ClockKind::Real, sched);
        let worked: Vec<u64> = r.devices.iter().map(|d| d.jobs).collect();
        assert!(worked.iter().all(|&j| j > 0), "{sched}: a device did nothing: {worked:?}");
        assert!(r.transfers > 0, "{sched}: no block crossed the channel");
        assert!(r.model.samples > 0);
    }
}

#[test]
fn virtual_clock_on_the_papers_cluster() {
    let r = run("hpg17-fig7.toml", ClockKind::Virtual, "gmb");
    assert_eq!(r.clock, "virtual");
    assert_eq!(r.devices.len(), 84);
    assert!(r.devices.iter().filter(|d| d.jobs > 0).count() > 1);
}

#[test]
fn the_empty_backend_finishes_jobs_without_running_them() {
    let mut b = DcgBuilder::default();
    let m = b.memory("m", "empty", Bytes(1 << 30));
    b.compute("d", "empty", "none", m);
    let mut rt = Runtime::from_dcg(b.build());
    let class = rt.add_data_class(DataClass { name: "x".into(), semantics: Semantics::Replicable, merge: None });
    let d = rt.add_data(DataInfo { name: "x".into(), class, size: Bytes(10), merge_key: 0, tag: None }, std::sync::Arc::new(()), &[m]);
    let kind = rt.add_kind(JobKind {
        source: false,
        name: "never".into(),
        gathers: false,
        kernels: Kernels::host(std::sync::Arc::new(|_| Err("the empty backend ran a kernel".into()))),
        cost: ExecParams::linear(Seconds(1e-3), vec![]),
    });
    for _ in 0..5 {
        rt.submit(JobSpec { kind, inputs: vec![d], ..Default::default() });
    }
    let out = rt.run(&kairos_pathtracer::registry(), &RunOptions { clock: ClockKind::Real, validate: true, ..Default::default() }).unwrap();
    assert_eq!(out.report.jobs_run, 5);
}

#[test]
fn report_and_trace_carry_the_documented_fields() {
    let (rt, w) = setup("two-memories.toml", 4, 500);
    let kinds: Vec<String> = rt.kinds().iter().map(|k| k.name.clone()).collect();
    let out = rt.run(&kairos_pathtracer::registry(), &RunOptions { clock: ClockKind::Virtual, validate: true, ..Default::default() }).unwrap();
    w.check().unwrap();
    let v = serde_json::to_value(&out.report).unwrap();
    for key in ["clock", "scheduler", "makespan_s", "scheduler_s", "peak_rss_bytes", "devices", "channels", "memories", "prediction", "model"] {
        assert!(v.get(key).is_some(), "report lacks `{key}`: {v}");
    }
    for key in ["busy_s", "fetch_s", "setup_s", "idle_s"] {
        assert!(v["devices"][0].get(key).is_some(), "device report lacks `{key}`");
    }
    assert!(v["channels"][0].get("utilization").is_some() && v["channels"][0].get("bytes").is_some());
    assert!(v["memories"][0].get("capacity_bytes").is_some() && v["memories"][0].get("peak_bytes").is_some());
    assert!(v["prediction"].get("accuracy").is_some() && v["model"].get("median_rel_error").is_some());
    for m in &out.report.memories {
        assert!(m.peak_bytes <= m.capacity_bytes);
    }
    let dcg = Dcg::from_spec(&ClusterSpec::load(&cluster("two-memories.toml"), &kairos_pathtracer::registry()).unwrap());
    let trace = kairos_runtime::trace::chrome_trace(&dcg, &out.schedule, &kinds);
    let events = trace["traceEvents"].as_array().unwrap();
    let actual = events.iter().filter(|e| e["ph"] == "X" && e["pid"] == 1).count();
    let planned = events.iter().filter(|e| e["ph"] == "X" && e["pid"] == 2).count();
    assert_eq!(actual as u64, out.report.jobs_run + out.report.transfers);
    assert!(planned >= actual);
}

const KEPT_OFF: &str = r#"name = "kept-off"
[[node]]
name = "local"
memory = [{ name = "ram", kind = "host", capacity = "16 GiB", holds = ["scene"] }]
compute = [
    { name = "a", backend = "cpu", class = "core", memory = "ram", FILTER },
    { name = "b", backend = "cpu", class = "core", memory = "ram" },
]
"#;

fn kept_off(filter: &str, clock: ClockKind) -> Result<Report, RunError> {
    let reg = kairos_pathtracer::registry();
    let spec = ClusterSpec::parse(&KEPT_OFF.replace("FILTER", filter), "kept-off.toml".as_ref(), &reg).unwrap();
    let mut rt = Runtime::new(&spec);
    let home = rt.dcg().holders("scene")[0];
    let w = ray_workload(&mut rt, &[2_000_000; 4], &[home; 4], 2000, 7);
    let out = rt.run(&reg, &RunOptions { clock, validate: true, ..Default::default() })?;
    w.check().unwrap();
    Ok(out.report)
}

#[test]
fn a_compute_entry_keeps_the_kinds_it_names_off_its_devices() {
    for clock in [ClockKind::Virtual, ClockKind::Real] {
        let r = kept_off(r#"not_kinds = ["trace"]"#, clock).unwrap();
        let a = r.devices.iter().find(|d| d.name == "local.a").unwrap();
        let b = r.devices.iter().find(|d| d.name == "local.b").unwrap();
        assert_eq!(a.jobs, 0, "{clock:?}: local.a ran {:?}", a.jobs_by_kind);
        assert!(b.jobs > 0, "{clock:?}");
        let r = kept_off(r#"kinds = ["trace"]"#, clock).unwrap();
        assert!(r.devices.iter().all(|d| d.jobs > 0), "{clock:?}: with `kinds` naming its only kind both devices run: {:?}", r.devices);
    }
}

#[test]
fn a_kind_the_application_lacks_is_an_error_at_its_line() {
    let e = kept_off(r#"kinds = ["tracee"]"#, ClockKind::Virtual).unwrap_err().to_string();
    assert!(e.contains("kept-off.toml:6:") && e.contains("job kind `tracee`") && e.contains("its kinds: trace"), "{e}");
}
