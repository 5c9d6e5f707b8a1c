//! The device connectivity graph (Sec. 3.2): memory devices are vertices, channels are
//! directed edges, compute devices hang on the one memory they read and write.
//! Storage is index-based (`MemId`, `ChanId`, `DevId` index parallel `Vec`s); the edge
//! structure is a `petgraph` graph whose node and edge indices equal those ids.

use crate::units::{Bytes, BytesPerSec, Seconds};
use petgraph::graph::{DiGraph, EdgeIndex, NodeIndex};

pub use crate::ids::{ChanId, ClassId, DevId, LinkId, MemId};

/// `T_trans = latency + size / bandwidth`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelParams {
    pub latency: Seconds,
    pub bandwidth: BytesPerSec,
}

impl ChannelParams {
    pub fn time(&self, size: Bytes) -> Seconds {
        self.latency + size / self.bandwidth
    }
}

/// What a memory is, as far as the runtime and schedulers care: properties, never a name.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct MemoryProps {
    /// Host code (a host kernel, a CPU thread) reads its payloads in place: this process's
    /// RAM. A GPU's memory is not.
    pub host_visible: bool,
    /// It holds extents of files ([`OnDisk`](crate::OnDisk)), not loaded data: a job never
    /// reads from it, and a transfer out of it reads the file.
    pub file_backed: bool,
}

impl MemoryProps {
    pub const HOST: MemoryProps = MemoryProps { host_visible: true, file_backed: false };
    pub const FILES: MemoryProps = MemoryProps { host_visible: false, file_backed: true };
    /// A device's own memory (a GPU's).
    pub const DEVICE: MemoryProps = MemoryProps { host_visible: false, file_backed: false };
}

#[derive(Debug, Clone)]
pub struct MemoryDevice {
    pub name: String,
    pub kind: String,
    /// What its backend says it is (a spec gets it from the registry).
    pub props: MemoryProps,
    pub capacity: Bytes,
    pub node: usize,
    pub holds: Vec<String>,
}

#[derive(Debug, Clone)]
pub struct Channel {
    pub name: String,
    pub from: MemId,
    pub to: MemId,
    pub kind: String,
    /// The spec's figures: the planning model's starting point and the virtual clock's truth.
    pub params: ChannelParams,
    pub links: Vec<LinkId>,
}

#[derive(Debug, Clone)]
pub struct ComputeDevice {
    pub name: String,
    pub backend: String,
    pub class: ClassId,
    pub memory: MemId,
    pub node: usize,
}

#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    pub bandwidth: BytesPerSec,
}

/// The DCG. Immutable once built.
#[derive(Debug, Clone)]
pub struct Dcg {
    graph: DiGraph<MemId, ChanId>,
    memories: Vec<MemoryDevice>,
    channels: Vec<Channel>,
    computes: Vec<ComputeDevice>,
    links: Vec<Link>,
    classes: Vec<String>,
    nodes: Vec<String>,
    devices_at: Vec<Vec<DevId>>,
}

impl Dcg {
    pub fn memories(&self) -> &[MemoryDevice] {
        &self.memories
    }
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }
    pub fn computes(&self) -> &[ComputeDevice] {
        &self.computes
    }
    pub fn links(&self) -> &[Link] {
        &self.links
    }
    pub fn nodes(&self) -> &[String] {
        &self.nodes
    }
    pub fn memory(&self, m: MemId) -> &MemoryDevice {
        &self.memories[m.index()]
    }
    pub fn channel(&self, c: ChanId) -> &Channel {
        &self.channels[c.index()]
    }
    pub fn compute(&self, d: DevId) -> &ComputeDevice {
        &self.computes[d.index()]
    }
    pub fn class_name(&self, c: ClassId) -> &str {
        &self.classes[c.index()]
    }
    pub fn classes(&self) -> &[String] {
        &self.classes
    }
    pub fn class_id(&self, name: &str) -> Option<ClassId> {
        self.classes.iter().position(|c| c == name).map(|i| ClassId(i as u16))
    }
    pub fn mem_ids(&self) -> impl Iterator<Item = MemId> + use<> {
        (0..self.memories.len() as u32).map(MemId)
    }
    pub fn dev_ids(&self) -> impl Iterator<Item = DevId> + use<> {
        (0..self.computes.len() as u32).map(DevId)
    }
    pub fn chan_ids(&self) -> impl Iterator<Item = ChanId> + use<> {
        (0..self.channels.len() as u32).map(ChanId)
    }
    /// Compute devices attached to memory `m`.
    pub fn devices_at(&self, m: MemId) -> &[DevId] {
        &self.devices_at[m.index()]
    }
    /// Channels leaving memory `m`.
    pub fn out_channels(&self, m: MemId) -> impl Iterator<Item = ChanId> + '_ {
        self.graph.edges(NodeIndex::new(m.index())).map(|e| *e.weight())
    }
    pub fn find_memory(&self, name: &str) -> Option<MemId> {
        self.memories.iter().position(|m| m.name == name).map(|i| MemId(i as u32))
    }
    pub fn find_channel(&self, from: MemId, to: MemId) -> Option<ChanId> {
        self.graph.find_edge(NodeIndex::new(from.index()), NodeIndex::new(to.index())).map(|e| self.graph[e])
    }
    pub fn find_device(&self, name: &str) -> Option<DevId> {
        self.computes.iter().position(|m| m.name == name).map(|i| DevId(i as u32))
    }
    /// Memories that hold data set `tag` at the start.
    pub fn holders(&self, tag: &str) -> Vec<MemId> {
        self.mem_ids().filter(|&m| self.memory(m).holds.iter().any(|h| h == tag)).collect()
    }
}

/// Builds a DCG in code (tests, embedders that do not write a spec).
#[derive(Debug, Default)]
pub struct DcgBuilder {
    nodes: Vec<String>,
    memories: Vec<MemoryDevice>,
    channels: Vec<Channel>,
    computes: Vec<ComputeDevice>,
    links: Vec<Link>,
    classes: Vec<String>,
}

impl DcgBuilder {
    pub fn memory(&mut self, name: &str, kind: &str, capacity: Bytes) -> MemId {
        if self.nodes.is_empty() {
            self.nodes.push("local".into());
        }
        self.memory_on(0, name, kind, capacity, vec![])
    }
    /// Starts a node: memories added with [`memory_at`](Self::memory_at) it belong to it.
    pub fn node(&mut self, name: &str) -> usize {
        self.nodes.push(name.into());
        self.nodes.len() - 1
    }
    pub fn memory_at(&mut self, node: usize, name: &str, kind: &str, capacity: Bytes) -> MemId {
        self.memory_on(node, name, kind, capacity, vec![])
    }
    fn memory_on(&mut self, node: usize, name: &str, kind: &str, capacity: Bytes, holds: Vec<String>) -> MemId {
        self.memories.push(MemoryDevice { name: name.into(), kind: kind.into(), props: MemoryProps::HOST, capacity, node, holds });
        MemId(self.memories.len() as u32 - 1)
    }
    /// What memory `m` is; a memory added in code is host RAM until this says otherwise.
    pub fn set_props(&mut self, m: MemId, props: MemoryProps) {
        self.memories[m.index()].props = props;
    }
    pub fn hold(&mut self, m: MemId, tag: &str) {
        self.memories[m.index()].holds.push(tag.into());
    }
    /// A channel of kind `copy` (a name only tests and embedders that build a DCG in code see).
    pub fn channel(&mut self, from: MemId, to: MemId, latency: Seconds, bandwidth: BytesPerSec) -> ChanId {
        self.channel_full(from, to, "copy", latency, bandwidth, vec![])
    }
    pub fn link(&mut self, name: &str, bandwidth: BytesPerSec) -> LinkId {
        self.links.push(Link { name: name.into(), bandwidth });
        LinkId(self.links.len() as u32 - 1)
    }
    pub fn channel_full(&mut self, from: MemId, to: MemId, kind: &str, latency: Seconds, bandwidth: BytesPerSec, links: Vec<LinkId>) -> ChanId {
        let name = format!("{}->{}", self.memories[from.index()].name, self.memories[to.index()].name);
        self.channels.push(Channel { name, from, to, kind: kind.into(), params: ChannelParams { latency, bandwidth }, links });
        ChanId(self.channels.len() as u32 - 1)
    }
    pub fn compute(&mut self, name: &str, backend: &str, class: &str, memory: MemId) -> DevId {
        let node = self.memories[memory.index()].node;
        self.compute_on(node, name, backend, class, memory)
    }
    fn compute_on(&mut self, node: usize, name: &str, backend: &str, class: &str, memory: MemId) -> DevId {
        let class = match self.classes.iter().position(|c| c == class) {
            Some(i) => ClassId(i as u16),
            None => {
                self.classes.push(class.into());
                ClassId(self.classes.len() as u16 - 1)
            }
        };
        self.computes.push(ComputeDevice { name: name.into(), backend: backend.into(), class, memory, node });
        DevId(self.computes.len() as u32 - 1)
    }
    pub fn build(self) -> Dcg {
        let mut graph = DiGraph::with_capacity(self.memories.len(), self.channels.len());
        for i in 0..self.memories.len() {
            graph.add_node(MemId(i as u32));
        }
        for (i, c) in self.channels.iter().enumerate() {
            let e: EdgeIndex = graph.add_edge(NodeIndex::new(c.from.index()), NodeIndex::new(c.to.index()), ChanId(i as u32));
            debug_assert_eq!(e.index(), i);
        }
        let mut devices_at = vec![Vec::new(); self.memories.len()];
        for (i, d) in self.computes.iter().enumerate() {
            devices_at[d.memory.index()].push(DevId(i as u32));
        }
        Dcg {
            graph,
            memories: self.memories,
            channels: self.channels,
            computes: self.computes,
            links: self.links,
            classes: self.classes,
            nodes: if self.nodes.is_empty() { vec!["local".into()] } else { self.nodes },
            devices_at,
        }
    }
}
