//! E-jobs: kinds registered by the app and jobs with explicit dependencies. What a kernel
//! sees of its job is in `job_ctx`.

use crate::data::DataId;
pub use crate::job_ctx::{DataRef, JobCtx, SpawnReq};
pub use crate::kernel::HostKernel;
use crate::timing::ExecParams;
use crate::units::{Bytes, Seconds};

pub use crate::ids::{JobId, KindId};

#[derive(Clone)]
pub struct JobKind {
    pub name: String,
    /// Its kernels by format. A job runs only on devices whose backend runs one of them.
    pub kernels: crate::kernel::Kernels,
    /// Planning constants where the spec gives none for a device class.
    pub cost: ExecParams,
    /// Whether jobs of this kind may move [anchored](crate::data::Semantics::Anchored) inputs
    /// to where they run (a compose of per-node framebuffers); others run where those are.
    pub gathers: bool,
    /// Whether jobs of this kind start new work from next to nothing (a tile of camera rays
    /// from a tile id): they are placed only while the memory keeps room for two of the
    /// largest replicable blocks beyond its live data, so the work they start cannot fill
    /// the memory that draining it needs. Other kinds drain work and are never held back.
    pub source: bool,
}

impl std::fmt::Debug for JobKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JobKind").field("name", &self.name).field("kernels", &self.kernels).finish()
    }
}

/// A job as the app submits it.
#[derive(Clone, Debug, Default)]
pub struct JobSpec {
    pub kind: KindId,
    pub inputs: Vec<DataId>,
    /// Jobs that must finish first (ordering without data).
    pub after: Vec<JobId>,
    /// Bytes of new data the job will create, reserved in its memory while it runs.
    pub output_estimate: Bytes,
    /// Input sizes for the timing model when they differ from the inputs' (predictions).
    pub size_hint: Option<Vec<Bytes>>,
}

#[derive(Clone, Debug, PartialEq, Eq, Copy)]
pub enum JobState {
    /// In the global queue.
    Queued,
    /// On a device's timeline.
    Planned,
    Running,
    Done,
    /// A predicted job that did not happen, or a member merged into another job.
    Discarded,
}

#[derive(Clone, Debug)]
pub struct Job {
    pub id: JobId,
    pub kind: KindId,
    pub inputs: Vec<DataId>,
    pub after: Vec<JobId>,
    pub output_estimate: Bytes,
    pub size_hint: Option<Vec<Bytes>>,
    /// The job whose run created this one (or, for a prediction, will create it).
    pub parent: Option<JobId>,
    pub predicted: bool,
    pub enqueued: Seconds,
    pub state: JobState,
}

/// All jobs of a run, the global queue of ready jobs, and who waits for whom.
///
/// A job is *ready* (in the queue) once every job in its `after` list is planned; inputs
/// either exist somewhere or are declared outputs of a planned E-job.
#[derive(Debug, Default, Clone)]
pub struct JobTable {
    jobs: Vec<Job>,
    queue: std::collections::BTreeSet<JobId>,
    unplanned_deps: std::collections::HashMap<JobId, usize>,
    dependents: std::collections::HashMap<JobId, Vec<JobId>>,
    exec_of: std::collections::HashMap<JobId, u32>,
}

impl JobTable {
    pub fn get(&self, j: JobId) -> &Job {
        &self.jobs[j.index()]
    }
    pub fn get_mut(&mut self, j: JobId) -> &mut Job {
        &mut self.jobs[j.index()]
    }
    pub fn len(&self) -> usize {
        self.jobs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty()
    }
    pub fn iter(&self) -> impl Iterator<Item = &Job> {
        self.jobs.iter()
    }
    /// The ready jobs, oldest first.
    pub fn queue(&self) -> &std::collections::BTreeSet<JobId> {
        &self.queue
    }
    /// Jobs submitted but not yet ready.
    pub fn blocked(&self) -> usize {
        self.unplanned_deps.len()
    }
    /// The E-job a planned job runs in.
    pub fn exec_of(&self, j: JobId) -> Option<u32> {
        self.exec_of.get(&j).copied()
    }

    /// Adds a job; it enters the queue at once unless it waits for unplanned jobs.
    pub fn submit(&mut self, spec: JobSpec, parent: Option<JobId>, predicted: bool, now: Seconds) -> JobId {
        let id = JobId(self.jobs.len() as u64);
        // Blocked jobs are `Queued` too: both wait for planning.
        let waiting: Vec<JobId> = spec.after.iter().copied().filter(|d| self.jobs[d.index()].state == JobState::Queued).collect();
        for d in &waiting {
            self.dependents.entry(*d).or_default().push(id);
        }
        self.jobs.push(Job {
            id,
            kind: spec.kind,
            inputs: spec.inputs,
            after: spec.after,
            output_estimate: spec.output_estimate,
            size_hint: spec.size_hint,
            parent,
            predicted,
            enqueued: now,
            state: JobState::Queued,
        });
        if waiting.is_empty() {
            self.queue.insert(id);
        } else {
            self.unplanned_deps.insert(id, waiting.len());
        }
        id
    }

    /// A queued job was placed in E-job `exec`; jobs waiting only for it become ready and
    /// are returned.
    pub fn mark_planned(&mut self, j: JobId, exec: u32) -> Vec<JobId> {
        let mut ready = Vec::new();
        assert!(self.queue.remove(&j), "placing job {j:?}, which is not queued");
        self.jobs[j.index()].state = JobState::Planned;
        self.exec_of.insert(j, exec);
        if let Some(ds) = self.dependents.remove(&j) {
            for d in ds {
                // A dependent discarded meanwhile waits for nothing.
                let Some(n) = self.unplanned_deps.get_mut(&d) else { continue };
                *n -= 1;
                if *n == 0 {
                    self.unplanned_deps.remove(&d);
                    self.queue.insert(d);
                    ready.push(d);
                }
            }
        }
        ready
    }

    /// A queued job leaves without running (absorbed by a merge, or a prediction dropped).
    pub fn discard_queued(&mut self, j: JobId) {
        self.queue.remove(&j);
        self.unplanned_deps.remove(&j);
        self.jobs[j.index()].state = JobState::Discarded;
    }

    /// A planned job is taken back to the queue (its E-job was cancelled).
    pub fn requeue(&mut self, j: JobId) {
        self.exec_of.remove(&j);
        self.jobs[j.index()].state = JobState::Queued;
        self.queue.insert(j);
    }

    pub fn set_state(&mut self, j: JobId, s: JobState) {
        self.jobs[j.index()].state = s;
    }
}
