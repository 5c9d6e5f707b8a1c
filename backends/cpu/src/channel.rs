//! A channel between two host memories: one thread per channel, transfers in order.

use crossbeam::channel::{Sender, unbounded};
use kairos_runtime::backend::{BackendError, ChannelBackend, ChannelUnit, Event, TransferWork};
use kairos_runtime::dcg::Channel;
use std::time::Instant;

#[derive(Debug)]
pub struct MemcpyChannel;

impl ChannelBackend for MemcpyChannel {
    fn describe(&self) -> &str {
        "between two host memories of this process (hands the block over)"
    }
    fn open(&self, ch: &Channel, events: Sender<Event>) -> Result<Box<dyn ChannelUnit>, BackendError> {
        let (tx, rx) = unbounded::<TransferWork>();
        std::thread::Builder::new()
            .name(format!("kairos-{}", ch.name))
            .spawn(move || {
                for w in rx {
                    let started = Instant::now();
                    let payload = Ok(w.payload);
                    let ended = Instant::now();
                    if events.send(Event::Transfer { transfer: w.transfer, payload, io_bytes: 0, started, ended }).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| BackendError { backend: "memcpy".into(), message: format!("cannot start channel thread: {e}") })?;
        Ok(Box::new(MemcpyUnit { tx }))
    }
}

struct MemcpyUnit {
    tx: Sender<TransferWork>,
}

impl ChannelUnit for MemcpyUnit {
    fn submit(&mut self, work: TransferWork) {
        self.tx.send(work).expect("channel thread alive while its unit exists");
    }
}
