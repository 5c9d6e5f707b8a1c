//! The disk→RAM channel: one thread, transfers in order, each a real read of its extent.

use kairos_backend_sdk::Worker;
use kairos_runtime::OnDisk;
use kairos_runtime::backend::{BackendError, ChannelUnit, Event, EventSender, TransferWork};
use kairos_runtime::data::Payload;
use kairos_runtime::dcg::Channel;
use std::collections::HashMap;
use std::fs::File;
use std::path::PathBuf;
use std::time::Instant;

/// Open files kept per channel; past this many, the oldest are closed.
const OPEN_FILES: usize = 64;

pub(crate) fn open(ch: &Channel, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
    let name = ch.name.clone();
    let mut files = Files::default();
    let w = Worker::spawn(super::NAME, &ch.name, events, move |w: TransferWork| {
        crate::give_back_freed_heap();
        let started = Instant::now();
        let (payload, io_bytes) = match read(&mut files, &w.payload) {
            Ok((p, n)) => (Ok(p), n),
            Err(e) => (Err(e), 0),
        };
        let ended = Instant::now();
        tracing::debug!(channel = %name, bytes = io_bytes, secs = (ended - started).as_secs_f64(), "disk read");
        Event::Transfer { transfer: w.transfer, payload, io_bytes, started, ended }
    })?;
    Ok(Box::new(DiskUnit(w)))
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

struct DiskUnit(Worker<TransferWork>);

impl ChannelUnit for DiskUnit {
    fn submit(&mut self, work: TransferWork) {
        self.0.submit(work);
    }
}
