//! Job prediction (Sec. 5.2): the app guesses which jobs a job will spawn, so the scheduler
//! can plan their fetches before they exist.
//!
//! A predicted job is submitted like a real one, waits for its parent, and is planned like
//! any other job. When the parent finishes, each prediction is checked against what the
//! parent really spawned: a real job of the same kind that reads every block the
//! prediction named confirms it. Either way the predicted E-job is dropped (the real job is
//! planned in its place, and finds the prefetched blocks where the prediction put them);
//! predictions made from a dropped prediction are dropped with it. T-jobs already planned
//! for a dropped prediction still run: they only warm a cache.

use crate::data::{DataId, DataTable, Payload};
use crate::job::{Job, KindId};
use crate::units::Bytes;

/// One predicted job.
#[derive(Debug, Clone)]
pub struct Prediction {
    pub kind: KindId,
    /// Blocks that exist now and the job will read (what is worth prefetching).
    pub inputs: Vec<DataId>,
    /// Predicted sizes of all inputs of the real job, for the timing model.
    pub sizes: Vec<Bytes>,
}

/// One job a finished job asked for, whether it became a job of its own or merged into a
/// queued one: what predictions are checked and learnt against.
#[derive(Debug, Clone, PartialEq)]
pub struct Spawned {
    pub kind: KindId,
    /// Its inputs that existed before the parent ran (the blocks a prediction can name).
    pub existing: Vec<DataId>,
    /// The sizes of all its inputs, those the parent created included.
    pub sizes: Vec<Bytes>,
}

/// Reads the payload of a data set where some memory of this node holds it (`None`: not
/// held in a memory the runtime can read, or not yet written).
pub type ReadFn<'a> = &'a dyn Fn(DataId) -> Option<Payload>;

pub trait Predictor: Send {
    /// Jobs `job` is expected to spawn when it runs. `read` gives what its inputs hold
    /// where they exist (a real job's queue), so a prediction can follow what is in them.
    fn predict(&mut self, job: &Job, data: &DataTable, read: ReadFn<'_>) -> Vec<Prediction>;
    /// What `job` really spawned, to learn from. `predicted` are the predictions made for it
    /// (empty when none were), in the order `predict` returned them.
    fn observe(&mut self, job: &Job, spawned: &[Spawned], predicted: &[Prediction], data: &DataTable);
}
