//! The disk→RAM channel: one thread, transfers in order, each a real read of its extent.

use crossbeam::channel::{Sender, unbounded};
use kairos_runtime::OnDisk;
use kairos_runtime::backend::{BackendError, ChannelBackend, ChannelUnit, Event, TransferWork};
use kairos_runtime::data::Payload;
use kairos_runtime::dcg::Channel;
use std::collections::HashMap;
use std::fs::File;
use std::path::PathBuf;
use std::time::Instant;

/// Open files kept per channel; past this many, the oldest are closed.
const OPEN_FILES: usize = 64;

#[derive(Debug)]
pub struct DiskChannel;

impl ChannelBackend for DiskChannel {
    fn describe(&self) -> &str {
        "reads blocks from files into host RAM (pread), then drops them from the page cache"
    }
    fn open(&self, ch: &Channel, events: Sender<Event>) -> Result<Box<dyn ChannelUnit>, BackendError> {
        let (tx, rx) = unbounded::<TransferWork>();
        let name = ch.name.clone();
        std::thread::Builder::new()
            .name(format!("kairos-{name}"))
            .spawn(move || {
                let mut files = Files::default();
                for w in rx {
                    crate::give_back_freed_heap();
                    let started = Instant::now();
                    let (payload, io_bytes) = match read(&mut files, &w.payload) {
                        Ok((p, n)) => (Ok(p), n),
                        Err(e) => (Err(e), 0),
                    };
                    let ended = Instant::now();
                    tracing::debug!(channel = %name, bytes = io_bytes, secs = (ended - started).as_secs_f64(), "disk read");
                    if events.send(Event::Transfer { transfer: w.transfer, payload, io_bytes, started, ended }).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| BackendError { backend: "disk".into(), message: format!("cannot start channel thread: {e}") })?;
        Ok(Box::new(DiskUnit { tx }))
    }
}

fn read(files: &mut Files, payload: &Payload) -> Result<(Payload, u64), String> {
    let extent = payload.downcast_ref::<OnDisk>().ok_or("a disk channel carries blocks from a disk memory only; this one is in memory")?;
    let f = files.get(&extent.path)?;
    let p = extent.read_from(f)?;
    crate::forget_pages(f, extent.offset, extent.len).map_err(|e| format!("{}: cannot drop cached pages: {e}", extent.path.display()))?;
    Ok((p, extent.len))
}

#[derive(Default)]
struct Files {
    open: HashMap<PathBuf, (File, u64)>,
    uses: u64,
}

impl Files {
    fn get(&mut self, path: &PathBuf) -> Result<&File, String> {
        self.uses += 1;
        if !self.open.contains_key(path) {
            if self.open.len() >= OPEN_FILES {
                let oldest = self.open.iter().min_by_key(|e| e.1.1).map(|e| e.0.clone()).expect("not empty");
                self.open.remove(&oldest);
            }
            let f = File::open(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
            self.open.insert(path.clone(), (f, 0));
        }
        let e = self.open.get_mut(path).expect("just opened");
        e.1 = self.uses;
        Ok(&e.0)
    }
}

struct DiskUnit {
    tx: Sender<TransferWork>,
}

impl ChannelUnit for DiskUnit {
    fn submit(&mut self, work: TransferWork) {
        self.tx.send(work).expect("channel thread alive while its unit exists");
    }
}
