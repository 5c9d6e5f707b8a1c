//! Job prediction: predicted jobs are planned like real ones (their fetches run ahead),
//! checked when their parent finishes, and dropped either way; the work done is unchanged.

use kairos_runtime::testing::*;
use kairos_runtime::*;

/// Predicts, for a job on block `b`, one job on each of the next `fan` blocks.
struct Neighbours {
    blocks: Vec<DataId>,
    fan: usize,
    observed: usize,
}

impl Predictor for Neighbours {
    fn predict(&mut self, job: &Job, data: &DataTable, _read: ReadFn<'_>) -> Vec<Prediction> {
        let Some(b) = self.blocks.iter().position(|&x| x == job.inputs[0]) else { return vec![] };
        // A predicted job carries its predicted sizes instead of a queue.
        let rays = match &job.size_hint {
            Some(h) => h[1],
            None => data.size(job.inputs[1]),
        };
        (1..=self.fan)
            .map(|k| Prediction {
                kind: job.kind,
                inputs: vec![self.blocks[(b + k) % self.blocks.len()]],
                sizes: vec![data.size(self.blocks[0]), Bytes(rays.0 / self.fan as u64)],
            })
            .collect()
    }
    fn observe(&mut self, _job: &Job, _spawned: &[Spawned], _predicted: &[Prediction], _data: &DataTable) {
        self.observed += 1;
    }
}

fn run(depth: usize, fan: usize) -> (Report, Schedule) {
    run_charged(depth, fan, 0.0)
}

/// With planning charged at `scale` times its wall time (0: free, so the runs do not depend
/// on this machine's speed).
fn run_charged(depth: usize, fan: usize, scale: f64) -> (Report, Schedule) {
    let mut b = DcgBuilder::default();
    let disk = b.memory("disk", "disk", Bytes(1 << 34));
    let ram = b.memory("ram", "host", Bytes(120 << 20));
    b.channel(disk, ram, Seconds(8e-3), BytesPerSec(130e6));
    b.compute("cpu0", "cpu", "core", ram);
    b.compute("cpu1", "cpu", "core", ram);
    let mut rt = Runtime::from_dcg(b.build());
    let w = ray_workload(&mut rt, &[20_000_000; 8], &[disk; 8], 3000, 5);
    let blocks: Vec<DataId> = (0..8).map(DataId).collect();
    rt.set_predictor(Box::new(Neighbours { blocks, fan, observed: 0 }));
    let out =
        rt.run(&registry(&["cpu"]), &RunOptions { predict_depth: depth, validate: true, sched_time_scale: scale, ..Default::default() }).unwrap();
    w.check().unwrap();
    (out.report, out.schedule)
}

#[test]
fn predictions_are_planned_checked_and_dropped() {
    let (r, s) = run(1, 3);
    assert!(r.prediction.predicted > 0);
    assert!(r.prediction.confirmed > 0 && r.prediction.confirmed <= r.prediction.predicted, "{:?}", r.prediction);
    assert!((r.prediction.accuracy - r.prediction.confirmed as f64 / r.prediction.predicted as f64).abs() < 1e-12);
    let planned = s.execs.iter().filter(|e| e.predicted).count();
    assert!(planned > 0, "no prediction was planned");
    assert!(s.execs.iter().filter(|e| e.predicted).all(|e| e.actual.is_none()), "a predicted E-job ran");
}

/// A planner busy more than half the time is what real work waits for: it plans no
/// predictions then (here charged a million times its wall time, so from the first round
/// on), and the work is still all done.
#[test]
fn a_saturated_planner_makes_no_predictions() {
    let (free, _) = run(1, 3);
    let (saturated, _) = run_charged(1, 3, 1e6);
    assert!(free.prediction.predicted > 0);
    assert!(
        saturated.prediction.predicted * 4 < free.prediction.predicted,
        "{} vs {} free",
        saturated.prediction.predicted,
        free.prediction.predicted
    );
}

#[test]
fn deeper_prediction_predicts_more_and_still_does_the_same_work() {
    let (r1, _) = run(1, 2);
    let (r2, _) = run(2, 2);
    assert!(r2.prediction.predicted > r1.prediction.predicted, "{} vs {}", r2.prediction.predicted, r1.prediction.predicted);
    let (r0, s0) = run(0, 2);
    assert_eq!(r0.prediction.predicted, 0);
    assert!(s0.execs.iter().all(|e| !e.predicted));
}

/// A predicted E-job never runs; real work planned behind it that could start does not
/// wait for it. At depth 2 on two threads placeholders head device timelines, and are
/// withdrawn for the work behind them; they are still scored, and the work is all done.
/// (Before a device whose timeline held only placeholders counted as fed, no round planned
/// real work behind them, and none was withdrawn.)
#[test]
fn real_work_passes_predicted_placeholders() {
    let (r, s) = run(2, 2);
    assert!(r.prediction.withdrawn > 0, "{:?}", r.prediction);
    assert!(r.prediction.withdrawn <= r.prediction.predicted);
    assert!(r.prediction.confirmed <= r.prediction.predicted, "{:?}", r.prediction);
    assert!(s.execs.iter().filter(|e| e.predicted).all(|e| e.actual.is_none()), "a predicted E-job ran");
    let (off, _) = run(0, 2);
    assert_eq!(off.prediction.withdrawn, 0);
    eprintln!("MAKESPAN d2 {} d0 {} d1 {}", r.makespan_s, off.makespan_s, run(1, 2).0.makespan_s);
}

/// Predicts, for every job, one job of its kind that reads no block.
struct Blockless;

impl Predictor for Blockless {
    fn predict(&mut self, job: &Job, data: &DataTable, _read: ReadFn<'_>) -> Vec<Prediction> {
        let rays = match &job.size_hint {
            Some(h) => *h.last().unwrap(),
            None => data.size(*job.inputs.last().unwrap()),
        };
        vec![Prediction { kind: job.kind, inputs: vec![], sizes: vec![Bytes(0), rays] }]
    }
    fn observe(&mut self, _job: &Job, _spawned: &[Spawned], _predicted: &[Prediction], _data: &DataTable) {}
}

fn run_blockless(depth: usize) -> Report {
    let mut b = DcgBuilder::default();
    let disk = b.memory("disk", "disk", Bytes(1 << 34));
    let ram = b.memory("ram", "host", Bytes(120 << 20));
    b.channel(disk, ram, Seconds(8e-3), BytesPerSec(130e6));
    b.compute("cpu0", "cpu", "core", ram);
    let mut rt = Runtime::from_dcg(b.build());
    let w = ray_workload(&mut rt, &[20_000_000; 4], &[disk; 4], 2000, 3);
    rt.set_predictor(Box::new(Blockless));
    let out = rt.run(&registry(&["cpu"]), &RunOptions { predict_depth: depth, validate: true, sched_time_scale: 0.0, ..Default::default() }).unwrap();
    w.check().unwrap();
    out.report
}

#[test]
fn a_last_level_prediction_that_fetches_nothing_is_not_made() {
    // At depth 1 it could only cost planning; at depth 2 the predictions made from it could
    // still fetch, so it is made there.
    assert_eq!(run_blockless(1).prediction.predicted, 0);
    assert!(run_blockless(2).prediction.predicted > 0);
}
