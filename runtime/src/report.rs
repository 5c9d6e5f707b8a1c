//! The JSON report every run writes. Fields are added, never renamed (the README documents
//! the schema).

use crate::timing::ModelError;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize, Default)]
pub struct DeviceReport {
    pub name: String,
    pub class: String,
    pub backend: String,
    pub jobs: u64,
    /// E-jobs run, by kind, each with the kernel format it ran in (`intersect (wgsl)`).
    pub jobs_by_kind: BTreeMap<String, u64>,
    /// Running E-jobs.
    pub busy_s: f64,
    /// Waiting with planned work whose inputs had not arrived.
    pub fetch_s: f64,
    /// The planning model's setup share of `busy_s`.
    pub setup_s: f64,
    /// No planned work at all.
    pub idle_s: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct ChannelReport {
    pub name: String,
    pub kind: String,
    pub transfers: u64,
    /// Declared bytes of the blocks carried (what the timing model sees).
    pub bytes: u64,
    /// Bytes the backend really moved through a device: read from disk, sent over a socket.
    pub io_bytes: u64,
    pub busy_s: f64,
    /// Bytes carried over what the channel's nominal bandwidth could carry in the makespan.
    pub utilization: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct LinkReport {
    pub name: String,
    pub bytes: u64,
    pub utilization: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct MemoryReport {
    pub name: String,
    pub kind: String,
    pub capacity_bytes: u64,
    pub peak_bytes: u64,
    /// E-job reads of replicable blocks here (a block read by several jobs counts each).
    pub block_reads: u64,
    /// Those whose copy had to be fetched: the first read after it arrived by transfer.
    pub block_misses: u64,
    /// `1 - misses / reads` (0 with no reads): how often the memory, as a cache of
    /// replicable blocks, already held what a job needed.
    pub hit_rate: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct PredictionReport {
    pub predicted: u64,
    pub confirmed: u64,
    /// Predictions whose placeholders were withdrawn so that real work could pass them
    /// (still scored).
    pub withdrawn: u64,
    /// confirmed / predicted (0 when nothing was predicted).
    pub accuracy: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct Report {
    pub clock: String,
    pub scheduler: String,
    pub cluster: String,
    pub makespan_s: f64,
    pub jobs_run: u64,
    /// Jobs absorbed into another queued job when their mergeable inputs merged.
    pub jobs_merged: u64,
    /// Planned E-jobs a device that ran dry took from the backlog of a twin in its memory.
    #[serde(default)]
    pub jobs_stolen: u64,
    /// Jobs that created more than their output estimate: what is over had to find room
    /// outside the job's reservation, and a run fails where there is none. Estimates are
    /// bounds, so this is 0 for an app whose estimates are right.
    #[serde(default)]
    pub jobs_beyond_estimate: u64,
    /// New work that became a job of its own, rather than joining a large queued job for
    /// the same block, because another device of its memory was idle.
    #[serde(default)]
    pub jobs_run_apart: u64,
    pub transfers: u64,
    pub bytes_moved: u64,
    /// Time spent inside the scheduler (measured on the wall clock).
    pub scheduler_s: f64,
    pub planning_rounds: u64,
    pub devices: Vec<DeviceReport>,
    pub channels: Vec<ChannelReport>,
    pub links: Vec<LinkReport>,
    pub memories: Vec<MemoryReport>,
    pub prediction: PredictionReport,
    pub model: ModelError,
    pub peak_rss_bytes: u64,
    /// Fields the app adds (rays, samples, ...), flattened into the top level.
    #[serde(flatten)]
    pub app: BTreeMap<String, serde_json::Value>,
}

/// The process's peak resident set (VmHWM), where the OS reports it.
/// Starts the peak resident set over from what is resident now (Linux: `clear_refs` 5), so
/// a run's report gives its own peak, not an earlier run's of the same process.
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1).and_then(|k| k.parse::<u64>().ok())))
        .map_or(0, |kib| kib * 1024)
}
