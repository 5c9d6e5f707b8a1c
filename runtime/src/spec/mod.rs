//! Cluster specs: the machine described as plain data (TOML), resolved into flat lists of
//! memories, compute devices, channels and links that the [`Dcg`](crate::Dcg) is built from.
//!
//! A spec names node types once (`[node_types.A]`) and instantiates them (`[[node]] type = "A"`);
//! `count = 8` on a compute entry makes eight devices `cpu0..cpu7`; a `[[network]]` joins the
//! named memory of every member node to every other with one channel per ordered pair, at the
//! smaller of the two NIC rates, each channel using its sender's NIC egress link and its
//! receiver's NIC ingress link, so a node's NIC never carries more than its rate in total.
//!
//! Every error names the file, the line and column, and a fix.

mod raw;
mod resolve;
mod subset;

use crate::registry::Registry;
use crate::timing::ExecParams;
use crate::units::{Bytes, BytesPerSec, Seconds};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A spec error: where it is and how to fix it.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{path}:{line}:{col}: {message}\n  help: {help}", path = .path.display())]
#[non_exhaustive]
pub struct SpecError {
    pub path: PathBuf,
    pub line: usize,
    pub col: usize,
    pub message: String,
    pub help: String,
}

/// The text of a spec, kept to turn byte spans into lines.
#[derive(Debug, Clone)]
pub struct SpecSource {
    pub path: PathBuf,
    pub text: String,
}

impl SpecSource {
    pub fn error(&self, span: &Range<usize>, message: impl Into<String>, help: impl Into<String>) -> SpecError {
        let (line, col) = line_col(&self.text, span.start);
        SpecError { path: self.path.clone(), line, col, message: message.into(), help: help.into() }
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

#[derive(Debug, Clone)]
pub struct NodeSpec {
    pub name: String,
    pub nic: Option<BytesPerSec>,
}

#[derive(Debug, Clone)]
pub struct MemorySpec {
    /// `node.memory`
    pub name: String,
    pub node: usize,
    pub kind: String,
    /// What its backend says it is.
    pub props: crate::dcg::MemoryProps,
    pub capacity: Bytes,
    /// Data sets (named by the app) this memory holds at the start.
    pub holds: Vec<String>,
    pub span: Range<usize>,
}

#[derive(Debug, Clone)]
pub struct ComputeSpec {
    /// `node.device` with the index appended when `count > 1`.
    pub name: String,
    pub node: usize,
    pub backend: String,
    pub class: String,
    /// Index into [`ClusterSpec::memories`].
    pub memory: usize,
    pub span: Range<usize>,
    /// Which job kinds may run here, as the spec restricts them.
    pub kinds: KindFilter,
}

/// A compute entry's `kinds` or `not_kinds`: the job kinds a device may run beyond its
/// backend's kernel formats. Kind names are the application's, checked when it runs.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum KindFilter {
    #[default]
    All,
    Only(Vec<String>, Range<usize>),
    Not(Vec<String>, Range<usize>),
}

impl KindFilter {
    pub fn allows(&self, kind: &str) -> bool {
        match self {
            KindFilter::All => true,
            KindFilter::Only(k, _) => k.iter().any(|n| n == kind),
            KindFilter::Not(k, _) => !k.iter().any(|n| n == kind),
        }
    }

    /// The names the filter lists, with where the list stands in the spec.
    pub fn named(&self) -> Option<(&[String], &Range<usize>)> {
        match self {
            KindFilter::All => None,
            KindFilter::Only(k, s) | KindFilter::Not(k, s) => Some((k, s)),
        }
    }
}

#[derive(Debug, Clone)]
pub struct ChannelSpec {
    /// `from->to`
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub kind: String,
    pub latency: Seconds,
    pub bandwidth: BytesPerSec,
    /// Shared links this channel's transfers occupy (indices into [`ClusterSpec::links`]).
    pub links: Vec<usize>,
    pub span: Range<usize>,
}

/// A resource several channels share, such as one direction of a node's NIC.
#[derive(Debug, Clone)]
pub struct LinkSpec {
    pub name: String,
    pub bandwidth: BytesPerSec,
}

/// An exec-time entry of the spec, keyed by device class and job kind name.
#[derive(Debug, Clone)]
pub struct ExecSpec {
    pub class: String,
    pub kind: String,
    pub params: ExecParams,
    pub span: Range<usize>,
}

/// The ground truth of the virtual clock.
#[derive(Debug, Clone, Default)]
pub struct TruthSpec {
    pub noise: f64,
    pub seed: u64,
    pub exec: Vec<ExecSpec>,
    pub scale: Vec<ScaleSpec>,
}

#[derive(Debug, Clone)]
pub struct ScaleSpec {
    pub class: Option<String>,
    pub device: Option<String>,
    pub channel: Option<String>,
    pub factor: f64,
}

/// A resolved, validated cluster spec.
#[derive(Debug, Clone)]
pub struct ClusterSpec {
    pub name: String,
    pub nodes: Vec<NodeSpec>,
    pub memories: Vec<MemorySpec>,
    pub computes: Vec<ComputeSpec>,
    pub channels: Vec<ChannelSpec>,
    pub links: Vec<LinkSpec>,
    pub exec: Vec<ExecSpec>,
    /// Device class → speed relative to the reference core of the app's default costs.
    pub speeds: Vec<(String, f64)>,
    pub truth: TruthSpec,
    /// The `[backend.NAME]` tables, handed to each backend as it is opened.
    pub backend_options: std::collections::BTreeMap<String, toml::Table>,
    pub source: SpecSource,
}

// Here, not in `dcg`, so that the graph does not depend on the spec format it may be read from.
impl crate::dcg::Dcg {
    /// The DCG a spec describes, its ids in the spec's order.
    pub fn from_spec(spec: &ClusterSpec) -> crate::dcg::Dcg {
        use crate::ids::{LinkId, MemId};
        let mut b = crate::dcg::DcgBuilder::default();
        for n in &spec.nodes {
            b.node(&n.name);
        }
        for m in &spec.memories {
            let id = b.memory_at(m.node, &m.name, &m.kind, m.capacity);
            b.set_props(id, m.props);
            for tag in &m.holds {
                b.hold(id, tag);
            }
        }
        for l in &spec.links {
            b.link(&l.name, l.bandwidth);
        }
        for c in &spec.channels {
            let links = c.links.iter().map(|&l| LinkId(l as u32)).collect();
            b.channel_full(MemId(c.from as u32), MemId(c.to as u32), &c.kind, c.latency, c.bandwidth, links);
        }
        for c in &spec.computes {
            // On its memory's node, `c.node`, as the spec resolved it.
            b.compute(&c.name, &c.backend, &c.class, MemId(c.memory as u32));
        }
        b.build()
    }
}

impl ClusterSpec {
    /// Reads and validates a spec file against the backends `registry` knows.
    pub fn load(path: &Path, registry: &Registry) -> Result<ClusterSpec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|e| SpecError {
            path: path.to_owned(),
            line: 0,
            col: 0,
            message: format!("cannot read the spec: {e}"),
            help: "check the path; specs ship under specs/clusters/".into(),
        })?;
        Self::parse(&text, path, registry)
    }

    /// Parses spec text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path, registry: &Registry) -> Result<ClusterSpec, SpecError> {
        let source = SpecSource { path: path.to_owned(), text: text.to_owned() };
        let raw: raw::RawSpec = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            source.error(&span, e.message().to_owned(), "see specs/clusters/workstation.toml for a complete example")
        })?;
        resolve::resolve(raw, source, registry)
    }

    pub fn memory_index(&self, name: &str) -> Option<usize> {
        self.memories.iter().position(|m| m.name == name)
    }

    /// Human summary, as `kairos spec check` prints it.
    pub fn summary(&self, registry: &Registry) -> String {
        use std::collections::BTreeMap;
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "cluster `{}` ({}): {} nodes, {} compute devices, {} memory devices, {} channels, {} shared links",
            self.name,
            self.source.path.display(),
            self.nodes.len(),
            self.computes.len(),
            self.memories.len(),
            self.channels.len(),
            self.links.len()
        );
        let mut by_kind: BTreeMap<(String, String), usize> = BTreeMap::new();
        for c in &self.computes {
            *by_kind.entry((c.backend.clone(), c.class.clone())).or_default() += 1;
        }
        let _ = writeln!(s, "compute devices by backend and class:");
        for ((b, c), n) in &by_kind {
            let _ = writeln!(s, "  {n:>4} × {b} / {c}{}", registry.availability_note(crate::backend::Role::Compute, b));
        }
        let mut mem_kinds: BTreeMap<&str, (usize, Bytes)> = BTreeMap::new();
        for m in &self.memories {
            let e = mem_kinds.entry(&m.kind).or_default();
            e.0 += 1;
            e.1 += m.capacity;
        }
        let _ = writeln!(s, "memory devices by kind:");
        for (k, (n, cap)) in &mem_kinds {
            let _ = writeln!(s, "  {n:>4} × {k}, {cap} in all{}", registry.availability_note(crate::backend::Role::Memory, k));
        }
        let mut chan_kinds: BTreeMap<&str, (usize, f64, f64)> = BTreeMap::new();
        for c in &self.channels {
            let e = chan_kinds.entry(&c.kind).or_insert((0, f64::INFINITY, 0.0));
            e.0 += 1;
            e.1 = e.1.min(c.bandwidth.0);
            e.2 = e.2.max(c.bandwidth.0);
        }
        let _ = writeln!(s, "channels by kind:");
        for (k, (n, lo, hi)) in &chan_kinds {
            let range = if lo == hi { format!("{}", BytesPerSec(*lo)) } else { format!("{} to {}", BytesPerSec(*lo), BytesPerSec(*hi)) };
            let _ = writeln!(s, "  {n:>4} × {k}, {range}{}", registry.availability_note(crate::backend::Role::Channel, k));
        }
        let mut holds: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for m in &self.memories {
            for h in &m.holds {
                holds.entry(h).or_default().push(&m.name);
            }
        }
        for (d, ms) in holds {
            let _ = writeln!(s, "data `{d}` starts on {}", ms.join(", "));
        }
        s
    }
}
