//! Opening a DCG's units through the backends that offer them, on the real clock: each
//! backend once per node that uses it, that node's memories first, then its compute
//! devices, then the channels leaving it (which see both endpoints' stores).
//!
//! A [`NodeBackend`] is dropped once its node's units are open: what the units share (a
//! device, a queue) they hold themselves.

use crate::backend::{ChannelUnit, ComputeUnit, Endpoint, Ends, EventSender, MemoryStore, NodeBackend, NodeInfo, Role};
use crate::dcg::{ChanId, Dcg, DevId, MemId};
use crate::error::RunError;
use crate::registry::Registry;
use std::collections::BTreeMap;

/// Opens units one at a time, each backend once per node.
pub struct Opener<'a> {
    dcg: &'a Dcg,
    registry: &'a Registry,
    options: &'a BTreeMap<String, toml::Table>,
    open: BTreeMap<(usize, String), Box<dyn NodeBackend>>,
    none: toml::Table,
}

impl std::fmt::Debug for Opener<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Opener").field("open", &self.open.keys().collect::<Vec<_>>()).finish()
    }
}

impl<'a> Opener<'a> {
    /// `options`: a spec's `[backend.NAME]` tables.
    pub fn new(dcg: &'a Dcg, registry: &'a Registry, options: &'a BTreeMap<String, toml::Table>) -> Opener<'a> {
        Opener { dcg, registry, options, open: BTreeMap::new(), none: toml::Table::new() }
    }

    fn node_backend(&mut self, node: usize, role: Role, name: &str, what: &str) -> Result<&mut Box<dyn NodeBackend>, RunError> {
        let b = self.registry.backend_for(role, name).ok_or_else(|| RunError::NotBuilt { backend: name.into(), what: what.into() })?;
        let key = (node, b.name().to_string());
        if !self.open.contains_key(&key) {
            let info = NodeInfo { name: &self.dcg.nodes()[node], index: node, options: self.options.get(b.name()).unwrap_or(&self.none) };
            let nb =
                b.open(&info).map_err(|e| RunError::Backend { message: format!("opening the {} backend on node {}: {e}", b.name(), info.name) })?;
            self.open.insert(key.clone(), nb);
        }
        Ok(self.open.get_mut(&key).expect("opened above"))
    }

    pub fn memory(&mut self, m: MemId) -> Result<Box<dyn MemoryStore>, RunError> {
        let mem = self.dcg.memory(m);
        let nb = self.node_backend(mem.node, Role::Memory, &mem.kind, &mem.name)?;
        nb.memory(mem).map_err(|e| RunError::Backend { message: e.to_string() })
    }

    pub fn compute(&mut self, d: DevId, events: EventSender) -> Result<Box<dyn ComputeUnit>, RunError> {
        let dev = self.dcg.compute(d);
        let nb = self.node_backend(dev.node, Role::Compute, &dev.backend, &dev.name)?;
        nb.compute(dev, events).map_err(|e| RunError::Backend { message: e.to_string() })
    }

    /// Channel `c`, between the memories whose opened stores are `from` and `to`.
    pub fn channel(
        &mut self,
        c: ChanId,
        from: &dyn MemoryStore,
        to: &dyn MemoryStore,
        events: EventSender,
    ) -> Result<Box<dyn ChannelUnit>, RunError> {
        let ch = self.dcg.channel(c);
        let dcg = self.dcg;
        let ends = Ends {
            from: Endpoint { memory: dcg.memory(ch.from), store: from.handle() },
            to: Endpoint { memory: dcg.memory(ch.to), store: to.handle() },
        };
        let node = dcg.memory(ch.from).node;
        let nb = self.node_backend(node, Role::Channel, &ch.kind, &ch.name)?;
        nb.channel(ch, ends, events).map_err(|e| RunError::Backend { message: e.to_string() })
    }
}

/// Every unit of a DCG, opened.
pub(crate) struct Opened {
    pub stores: Vec<Box<dyn MemoryStore>>,
    pub units: Vec<Box<dyn ComputeUnit>>,
    pub channels: Vec<Box<dyn ChannelUnit>>,
}

pub(crate) fn open_all(dcg: &Dcg, registry: &Registry, options: &BTreeMap<String, toml::Table>, events: &EventSender) -> Result<Opened, RunError> {
    let mut o = Opener::new(dcg, registry, options);
    let stores = dcg.mem_ids().map(|m| o.memory(m)).collect::<Result<Vec<_>, _>>()?;
    let units = dcg.dev_ids().map(|d| o.compute(d, events.clone())).collect::<Result<Vec<_>, _>>()?;
    let channels = dcg
        .chan_ids()
        .map(|c| {
            let ch = dcg.channel(c);
            o.channel(c, stores[ch.from.index()].as_ref(), stores[ch.to.index()].as_ref(), events.clone())
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Opened { stores, units, channels })
}
