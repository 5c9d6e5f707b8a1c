//! How a run fails.

use crate::ids::JobId;
use crate::sched::PlaceError;
use crate::schedule::Violation;
use crate::units::Bytes;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    #[error("unknown scheduler `{0}`; `--scheduler help` lists them")]
    UnknownScheduler(String),
    #[error("cannot plan: {0}")]
    Place(#[from] PlaceError),
    #[error("job {job:?} ({kind}) failed on {device}: {message}")]
    Kernel { job: JobId, kind: String, device: String, message: String },
    #[error("{memory} would exceed its capacity by {over}: {what}")]
    Capacity { memory: String, over: Bytes, what: String },
    #[error("backend: {message}")]
    Backend { message: String },
    #[error("the {backend} backend for {what} is not in this build; use the virtual clock or a build with it")]
    NotBuilt { backend: String, what: String },
    #[error("the run stalled: {detail}")]
    Stalled { detail: String },
    #[error("schedule invariant broken: {0}")]
    Invalid(Violation),
    #[error("{0}")]
    Setup(String),
    #[error("internal error (a bug): {0}")]
    Internal(String),
}
