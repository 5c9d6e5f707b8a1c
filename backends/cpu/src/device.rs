//! One worker thread per compute device; E-jobs run in submission order.

use crossbeam::channel::{Sender, unbounded};
use kairos_runtime::backend::{BackendError, ComputeBackend, ComputeUnit, Event, Work};
use kairos_runtime::dcg::ComputeDevice;
use std::time::Instant;

#[derive(Debug)]
pub struct CpuCompute;

impl ComputeBackend for CpuCompute {
    fn describe(&self) -> &str {
        "a worker thread on this machine's CPU, running host kernels"
    }
    fn open(&self, dev: &ComputeDevice, events: Sender<Event>) -> Result<Box<dyn ComputeUnit>, BackendError> {
        let (tx, rx) = unbounded::<Work>();
        std::thread::Builder::new()
            .name(format!("kairos-{}", dev.name))
            .spawn(move || {
                for mut w in rx {
                    let started = Instant::now();
                    let result = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (w.kernel)(&mut w.ctx))) {
                        Ok(r) => r,
                        Err(p) => Err(format!("kernel panicked: {}", panic_message(&p))),
                    };
                    let ended = Instant::now();
                    if events.send(Event::Exec { exec: w.exec, ctx: w.ctx, result, started, ended }).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| BackendError { backend: "cpu".into(), message: format!("cannot start worker thread: {e}") })?;
        Ok(Box::new(CpuUnit { tx }))
    }
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_else(|| "(no message)".into())
}

/// Dropping the unit closes its queue; the worker thread then ends.
struct CpuUnit {
    tx: Sender<Work>,
}

impl ComputeUnit for CpuUnit {
    fn submit(&mut self, work: Work) {
        // The worker only ends when this sender is dropped, so the send cannot fail.
        self.tx.send(work).expect("cpu worker alive while its unit exists");
    }
}
