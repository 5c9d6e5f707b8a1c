//! One thread per unit: work runs in submission order, and each piece's completion goes to
//! the executor as an event.

use crossbeam::channel::{Sender, unbounded};
use kairos_runtime::backend::{BackendError, Event, EventSender};

/// A named thread that runs `handle` on each submitted piece of work, in order, and sends
/// the event it returns. It ends when the `Worker` is dropped or the executor stops
/// listening.
#[derive(Debug)]
pub struct Worker<T: Send + 'static> {
    tx: Sender<T>,
}

impl<T: Send + 'static> Worker<T> {
    /// `backend` and `unit` name it in errors and in the thread's name (`kairos-UNIT`).
    pub fn spawn(
        backend: &str,
        unit: &str,
        events: EventSender,
        mut handle: impl FnMut(T) -> Event + Send + 'static,
    ) -> Result<Worker<T>, BackendError> {
        let (tx, rx) = unbounded::<T>();
        std::thread::Builder::new()
            .name(format!("kairos-{unit}"))
            .spawn(move || {
                for w in rx {
                    if events.send(handle(w)).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| BackendError::new(format!("{backend}: {unit}"), format!("cannot start its thread: {e}")))?;
        Ok(Worker { tx })
    }

    pub fn submit(&self, work: T) {
        // The thread ends only when this sender is dropped or the executor has gone: a send
        // that fails means no one is left to hear of the work.
        let _ = self.tx.send(work);
    }
}
