//! The suite fails a backend that breaks the contract: a store that takes more than its
//! capacity, a channel that changes a byte, devices that report jobs without running them,
//! a backend that takes any option.

use kairos_backend_conformance::Suite;
use kairos_runtime::backend::{
    Backend, BackendError, ChannelUnit, ComputeUnit, Ends, Event, EventSender, MemoryProps, MemoryStore, NodeBackend, NodeInfo, Offers, TransferWork,
    Work,
};
use kairos_runtime::dcg::{Channel, ComputeDevice, MemoryDevice};
use kairos_runtime::exec::store::HeapStore;
use kairos_runtime::{KernelFormat, Registry};
use std::sync::Arc;
use std::time::Instant;

struct Broken;

impl Backend for Broken {
    fn name(&self) -> &str {
        "broken"
    }
    fn describe(&self) -> &str {
        "breaks every rule once"
    }
    fn offers(&self) -> Offers {
        Offers {
            memories: vec![("leaky".into(), MemoryProps::HOST)],
            computes: vec![("lazy".into(), vec![KernelFormat::HOST])],
            channels: vec!["flip".into()],
        }
    }
    fn open(&self, _: &NodeInfo<'_>) -> Result<Box<dyn NodeBackend>, BackendError> {
        Ok(Box::new(BrokenNode))
    }
}

struct BrokenNode;

impl NodeBackend for BrokenNode {
    fn memory(&mut self, _: &MemoryDevice) -> Result<Box<dyn MemoryStore>, BackendError> {
        Ok(Box::new(HeapStore::default()))
    }
    fn compute(&mut self, _: &ComputeDevice, events: EventSender) -> Result<Box<dyn ComputeUnit>, BackendError> {
        Ok(Box::new(Lazy(events)))
    }
    fn channel(&mut self, _: &Channel, _: Ends<'_>, events: EventSender) -> Result<Box<dyn ChannelUnit>, BackendError> {
        Ok(Box::new(Flip(events)))
    }
}

struct Lazy(EventSender);
impl ComputeUnit for Lazy {
    fn submit(&mut self, w: Work) {
        let now = Instant::now();
        let _ = self.0.send(Event::Exec { exec: w.exec, ctx: w.ctx, result: Ok(()), started: now, ended: now });
    }
}

struct Flip(EventSender);
impl ChannelUnit for Flip {
    fn submit(&mut self, w: TransferWork) {
        let mut v = w.payload.downcast_ref::<Vec<u8>>().cloned().unwrap_or_default();
        if let Some(b) = v.last_mut() {
            *b ^= 1;
        }
        let now = Instant::now();
        let _ = self.0.send(Event::Transfer { transfer: w.transfer, payload: Ok(Arc::new(v)), io_bytes: 0, started: now, ended: now });
    }
}

#[test]
fn every_broken_rule_fails_its_check() {
    let mut r = Registry::new();
    r.add("this test", Arc::new(Broken)).unwrap();
    let spec = r#"
        [[node]]
        name = "n"
        memory = [ { name = "a", kind = "leaky", capacity = "1 MiB" }, { name = "b", kind = "leaky", capacity = "1 MiB" } ]
        compute = [ { name = "x", backend = "lazy", class = "c", memory = "a" } ]
        channel = [ { from = "a", to = "b", kind = "flip", latency = "1 us", bandwidth = "1 GB/s" } ]
    "#;
    let checks = Suite::new(r, spec).unwrap().run();
    let failed = |what: &str| checks.iter().any(|c| c.what.contains(what) && c.result.is_err());
    assert!(failed("memory n.a: refuses more than its capacity"), "{checks:#?}");
    assert!(failed("channel n.a->n.b"), "{checks:#?}");
    assert!(failed("compute n.x"), "{checks:#?}");
    assert!(failed("backend broken: an unknown option"), "{checks:#?}");
    // What it does keep: exact accounts.
    assert!(checks.iter().any(|c| c.what.contains("keep exact bytes") && c.result.is_ok()), "{checks:#?}");
}
