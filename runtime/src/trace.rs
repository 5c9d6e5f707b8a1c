//! Chrome / Perfetto trace of a run: one track per compute device and per channel, planned
//! intervals and actual ones side by side (open in ui.perfetto.dev or chrome://tracing).

use crate::dcg::Dcg;
use crate::schedule::{Schedule, TaskState};
use serde_json::{Value, json};

/// The trace as Chrome's JSON event format. `pid` 1 holds what happened, `pid` 2 the plan.
pub fn chrome_trace(dcg: &Dcg, sched: &Schedule, kind_names: &[String]) -> Value {
    let mut events = Vec::new();
    let us = |s: f64| (s * 1e6).round();
    for (pid, label) in [(1, "actual"), (2, "planned")] {
        events.push(json!({"ph": "M", "name": "process_name", "pid": pid, "args": {"name": label}}));
    }
    let ndev = dcg.computes().len();
    for (i, d) in dcg.computes().iter().enumerate() {
        for pid in [1, 2] {
            events.push(json!({"ph": "M", "name": "thread_name", "pid": pid, "tid": i, "args": {"name": d.name}}));
        }
    }
    for (i, c) in dcg.channels().iter().enumerate() {
        for pid in [1, 2] {
            events.push(json!({"ph": "M", "name": "thread_name", "pid": pid, "tid": ndev + i, "args": {"name": c.name}}));
        }
    }
    for e in &sched.execs {
        if e.state == TaskState::Cancelled {
            continue;
        }
        let name = &kind_names[e.kind.index()];
        let args = json!({"jobs": e.jobs.iter().map(|j| j.0).collect::<Vec<_>>(), "predicted": e.predicted, "inputs": e.inputs.iter().map(|d| d.0).collect::<Vec<_>>(), "bytes": e.sizes.iter().map(|b| b.0).collect::<Vec<_>>(), "planned_at": e.planned_at.0});
        events.push(json!({"ph": "X", "pid": 2, "tid": e.device.0, "name": name, "ts": us(e.at.start.0), "dur": us(e.at.len().0), "args": args}));
        if let Some(a) = e.actual {
            events.push(json!({"ph": "X", "pid": 1, "tid": e.device.0, "name": name, "ts": us(a.start.0), "dur": us(a.len().0), "args": args}));
        }
    }
    for x in &sched.transfers {
        if x.state == TaskState::Cancelled {
            continue;
        }
        let tid = ndev + x.chan.index();
        let args = json!({"data": x.data.0, "bytes": x.size.0});
        events.push(json!({"ph": "X", "pid": 2, "tid": tid, "name": "transfer", "ts": us(x.at.start.0), "dur": us(x.at.len().0), "args": args}));
        if let Some(a) = x.actual {
            events.push(json!({"ph": "X", "pid": 1, "tid": tid, "name": "transfer", "ts": us(a.start.0), "dur": us(a.len().0), "args": args}));
        }
    }
    json!({"traceEvents": events, "displayTimeUnit": "ms"})
}
