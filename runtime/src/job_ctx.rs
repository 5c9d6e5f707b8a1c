//! The context a kernel runs in: its job's inputs, and what it creates, spawns, consumes and
//! replaces, which the executor applies when it returns.

use crate::data::{DataInfo, Payload};
use crate::ids::{DataId, JobId, KindId};
use crate::units::{Bytes, Seconds};
use std::any::Any;

/// A reference to data in a kernel's spawn list: a block that exists, or one this kernel
/// has just created.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataRef {
    Existing(DataId),
    Created(usize),
}

#[derive(Clone, Debug)]
pub struct SpawnReq {
    pub kind: KindId,
    pub inputs: Vec<DataRef>,
    pub after: Vec<JobId>,
    pub output_estimate: Bytes,
}

/// What a kernel sees and what it leaves behind. Owned, so a backend can move it to a
/// worker thread and back.
pub struct JobCtx {
    pub job: JobId,
    pub kind: KindId,
    /// The compute device's name.
    pub device: String,
    /// Where the job runs: its device's memory and the node (of the DCG) it is on, for apps
    /// that keep state per node, such as framebuffers.
    pub memory: crate::dcg::MemId,
    pub node: usize,
    pub input_ids: Vec<DataId>,
    pub inputs: Vec<Payload>,
    /// When the job started, on the run's clock (virtual or real), for apps whose work
    /// depends on time: a client that streams frames for a while.
    pub started: Seconds,
    pub(crate) created: Vec<(DataInfo, Payload)>,
    pub(crate) spawned: Vec<SpawnReq>,
    pub(crate) consumed: Vec<usize>,
    pub(crate) replaced: Vec<(usize, Payload)>,
}

impl std::fmt::Debug for JobCtx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JobCtx").field("job", &self.job).field("device", &self.device).field("inputs", &self.input_ids).finish()
    }
}

impl JobCtx {
    /// The context of job `job` of `kind` on `device`, reading `inputs` (what the executor
    /// builds; public for backends' tests, which run units directly).
    pub fn new(job: JobId, kind: KindId, device: &crate::dcg::ComputeDevice, input_ids: Vec<DataId>, inputs: Vec<Payload>) -> JobCtx {
        JobCtx {
            job,
            kind,
            device: device.name.clone(),
            memory: device.memory,
            node: device.node,
            input_ids,
            inputs,
            started: Seconds::ZERO,
            created: Vec::new(),
            spawned: Vec::new(),
            consumed: Vec::new(),
            replaced: Vec::new(),
        }
    }

    /// Input `i` as its concrete type. A wrong type is a bug in the app: it panics.
    pub fn input<T: Any>(&self, i: usize) -> &T {
        self.inputs[i].downcast_ref::<T>().unwrap_or_else(|| panic!("input {i} of job {:?} is not a {}", self.job, std::any::type_name::<T>()))
    }

    /// Creates a block in this device's memory; `info.size` must be its real size.
    pub fn create(&mut self, info: DataInfo, payload: Payload) -> DataRef {
        self.created.push((info, payload));
        DataRef::Created(self.created.len() - 1)
    }

    pub fn spawn(&mut self, req: SpawnReq) {
        self.spawned.push(req);
    }

    /// Marks input `i` used up: the runtime drops the block when the job has finished (a
    /// ray queue whose rays were traced). Only movable or mergeable inputs may be consumed.
    pub fn consume(&mut self, i: usize) {
        if !self.consumed.contains(&i) {
            self.consumed.push(i);
        }
    }

    /// Gives input `i` a new payload of the same size once the job has finished (a framebuffer
    /// updated in place). Only movable inputs may be replaced: the job owns them.
    pub fn replace(&mut self, i: usize, payload: Payload) {
        self.replaced.push((i, payload));
    }

    /// The blocks created so far, in order.
    pub fn created(&self) -> impl Iterator<Item = (&DataInfo, &Payload)> {
        self.created.iter().map(|(i, p)| (i, p))
    }

    /// Bytes created so far.
    pub fn created_bytes(&self) -> Bytes {
        self.created.iter().map(|(i, _)| i.size).sum()
    }
}
