//! # kairos-runtime
//!
//! A heterogeneous task runtime for out-of-core workloads, built on the timeline scheduling
//! of Son & Yoon, "Timeline Scheduling for Out-of-Core Ray Batching" (HPG 2017): a device
//! connectivity graph ([`Dcg`]) of memories and channels, a linear [`TimingModel`] fitted by
//! least squares, per-device and per-channel [`Timeline`]s, the Greedy Makespan Balancing
//! scheduler ([`sched::Gmb`]) and the Smallest Datapath Contention router ([`route`]).
//! It knows nothing of rays and names no concrete backend: apps register job kinds and
//! data classes, backends register devices, memories and channels into a [`Registry`]
//! ([`backend`] says how).
//!
//! ## A complete small embedding
//!
//! Two memories joined by a slow channel, a worker on each; a data set that starts on the
//! first; a job kind that sums a block of numbers and a second that doubles the sum. Run on
//! the virtual clock, with durations from the spec's figures.
//!
//! ```
//! use kairos_runtime::*;
//! use std::sync::Arc;
//!
//! let spec = r#"
//!     [[node]]
//!     name = "n"
//!     memory = [ { name = "far",  kind = "host", capacity = "1 GiB", holds = ["numbers"] },
//!                { name = "near", kind = "host", capacity = "1 GiB" } ]
//!     compute = [ { name = "a", backend = "thread", class = "core", memory = "far" },
//!                 { name = "b", backend = "thread", class = "core", memory = "near" } ]
//!     channel = [ { from = "far", to = "near", kind = "copy", latency = "1 ms", bandwidth = "100 MB/s", duplex = true } ]
//! "#;
//! // The backends a spec may name: here only by name, since the virtual clock drives them.
//! // The threads run host kernels; the memories are host RAM.
//! let mut registry = Registry::new();
//! registry.add_known_memory("host", MemoryProps::HOST, "example").unwrap();
//! registry.add_known_compute("thread", &[KernelFormat::HOST], "example").unwrap();
//! registry.add_known(Role::Channel, "copy", "example").unwrap();
//! let spec = ClusterSpec::parse(spec, "example.toml".as_ref(), &registry).unwrap();
//!
//! let mut rt = Runtime::new(&spec);
//! let numbers = rt.add_data_class(DataClass { name: "numbers".into(), semantics: Semantics::Replicable, merge: None });
//! let sums = rt.add_data_class(DataClass { name: "sum".into(), semantics: Semantics::Movable, merge: None });
//! let per_byte = |bytes_per_s: f64| ExecParams::linear(Seconds(1e-4), vec![1.0 / bytes_per_s]);
//! let double = rt.add_kind(JobKind {
//!     source: false,
//!     name: "double".into(),
//!     gathers: false,
//!     kernels: Kernels::host(Arc::new(|ctx: &mut JobCtx| {
//!         let s = *ctx.input::<u64>(0);
//!         ctx.create(DataInfo { name: "result".into(), class: DataClassId(1), size: Bytes(8), merge_key: 0, tag: None }, Arc::new(2 * s));
//!         ctx.consume(0);
//!         Ok(())
//!     })),
//!     cost: per_byte(1e9),
//! });
//! let sum = rt.add_kind(JobKind {
//!     source: false,
//!     name: "sum".into(),
//!     gathers: false,
//!     kernels: Kernels::host(Arc::new(move |ctx: &mut JobCtx| {
//!         let s: u64 = ctx.input::<Vec<u64>>(0).iter().sum();
//!         let out = ctx.create(DataInfo { name: "sum".into(), class: sums, size: Bytes(8), merge_key: 0, tag: None }, Arc::new(s));
//!         ctx.spawn(SpawnReq { kind: double, inputs: vec![out], after: vec![], output_estimate: Bytes(8) });
//!         Ok(())
//!     })),
//!     cost: per_byte(1e8),
//! });
//! for i in 0..4u64 {
//!     let block: Vec<u64> = (0..1000).map(|x| x * i).collect();
//!     let info = DataInfo { name: format!("block{i}"), class: numbers, size: Bytes(8000), merge_key: 0, tag: Some("numbers".into()) };
//!     let d = rt.add_tagged(info, Arc::new(block)).unwrap();
//!     rt.submit(JobSpec { kind: sum, inputs: vec![d], output_estimate: Bytes(8), ..Default::default() });
//! }
//! let out = rt.run(&registry, &RunOptions { clock: ClockKind::Virtual, validate: true, ..Default::default() }).unwrap();
//! assert_eq!(out.report.jobs_run, 8);
//! let results: u64 = (0..out.data.len() as u32)
//!     .filter(|&i| out.data.info(DataId(i)).name == "result")
//!     .filter_map(|i| out.payload(DataId(i)))
//!     .map(|p| *p.downcast_ref::<u64>().unwrap())
//!     .sum();
//! assert_eq!(results, 2 * (0..4u64).map(|i| i * 499_500).sum::<u64>());
//! ```

pub mod backend;
pub mod calibrate;
pub mod data;
pub mod dcg;
pub mod error;
pub mod exec;
pub mod ids;
pub mod job;
pub mod job_ctx;
pub mod kernel;
pub mod ondisk;
pub mod predict;
pub mod registry;
pub mod report;
pub mod residency;
pub mod rng;
pub mod route;
mod runtime;
pub mod sched;
pub mod schedule;
pub mod spec;
pub mod testing;
pub mod timeline;
pub mod timing;
pub mod trace;
pub mod units;

pub use backend::{Availability, MemoryProps, Role};
pub use data::{DataClass, DataClassId, DataId, DataInfo, DataTable, Payload, Semantics};
pub use dcg::{ChanId, ClassId, Dcg, DcgBuilder, DevId, MemId};
pub use job::{DataRef, HostKernel, Job, JobCtx, JobId, JobKind, JobSpec, KindId, SpawnReq};
pub use kernel::{DeviceKernel, Kernel, KernelFormat, Kernels};
pub use ondisk::OnDisk;
pub use predict::{Prediction, Predictor, ReadFn, Spawned};
pub use registry::{Registry, RegistryError};
pub use report::Report;
pub use runtime::{ClockKind, Fault, RunError, RunOptions, RunOutcome, Runtime};
pub use schedule::{Schedule, Violation};
pub use spec::{ClusterSpec, SpecError};
pub use timeline::{Interval, Timeline};
pub use timing::{CHANNEL_BOUND, ChannelParams, EXEC_BOUND, ExecParams, TimingModel};
pub use units::{Bytes, BytesPerSec, Seconds};
