//! From raw TOML shapes to a flat, validated [`ClusterSpec`].

use super::raw::{RawChannel, RawCompute, RawExec, RawMemory, RawRate, RawSpec};
use super::*;
use crate::backend::{Availability, Role};
use std::collections::{BTreeMap, HashMap, VecDeque};
use toml::Spanned;

/// The most compute devices one `compute` entry may expand to: more threads or GPUs than any
/// node has, and few enough that a typo cannot exhaust memory.
const MAX_COUNT: u32 = 4096;

/// The largest capacity one memory may declare (1 EiB).
const MAX_CAPACITY: Bytes = Bytes(1 << 60);

struct Ctx<'a> {
    source: &'a SpecSource,
    registry: &'a Registry,
}

impl Ctx<'_> {
    fn err(&self, span: &Range<usize>, msg: impl Into<String>, help: impl Into<String>) -> SpecError {
        self.source.error(span, msg, help)
    }

    fn check_backend(&self, role: Role, name: &Spanned<String>) -> Result<(), SpecError> {
        match self.registry.availability(role, name.get_ref()) {
            Availability::Live | Availability::Known(_) => Ok(()),
            Availability::Unknown => Err(self.err(
                &name.span(),
                format!("unknown {} backend `{}`", role.word(), name.get_ref()),
                format!("use one of: {}", self.registry.names(role).join(", ")),
            )),
        }
    }
}

pub(super) fn resolve(raw: RawSpec, source: SpecSource, registry: &Registry) -> Result<ClusterSpec, SpecError> {
    let cx = Ctx { source: &source, registry };
    let mut nodes = Vec::new();
    let mut memories: Vec<MemorySpec> = Vec::new();
    let mut computes: Vec<ComputeSpec> = Vec::new();
    let mut channels: Vec<ChannelSpec> = Vec::new();
    let mut links: Vec<LinkSpec> = Vec::new();
    let mut node_index: HashMap<String, usize> = HashMap::new();
    // Per node: memory name -> index into `memories`.
    let mut node_mems: Vec<BTreeMap<String, usize>> = Vec::new();

    for node in &raw.node {
        let node = node.get_ref();
        let name = node.name.get_ref().clone();
        if name.is_empty() || name.contains('.') || name.contains("->") {
            return Err(cx.err(&node.name.span(), format!("node name `{name}` is not usable"), "use a non-empty name without `.` or `->`"));
        }
        if node_index.contains_key(&name) {
            return Err(cx.err(&node.name.span(), format!("duplicate node name `{name}`"), "give every [[node]] its own name"));
        }
        let template = match &node.ty {
            Some(t) => match raw.node_types.get(t.get_ref()) {
                Some(tt) => tt.get_ref().clone(),
                None => {
                    let known: Vec<&str> = raw.node_types.keys().map(|s| s.as_str()).collect();
                    return Err(cx.err(
                        &t.span(),
                        format!("node `{name}` has unknown type `{}`", t.get_ref()),
                        format!("define [node_types.{}] or use one of: {}", t.get_ref(), known.join(", ")),
                    ));
                }
            },
            None => Default::default(),
        };
        let ni = nodes.len();
        node_index.insert(name.clone(), ni);
        nodes.push(NodeSpec { name: name.clone(), nic: node.nic.or(template.nic) });

        let mut mems = BTreeMap::new();
        let all_mems: Vec<&Spanned<RawMemory>> = template.memory.iter().chain(node.memory.iter()).collect();
        for m in all_mems {
            let mspan = m.span();
            let m = m.get_ref();
            let mname = m.name.get_ref();
            if mems.contains_key(mname) {
                return Err(cx.err(&m.name.span(), format!("node `{name}` has two memories named `{mname}`"), "rename one of them"));
            }
            cx.check_backend(Role::Memory, &m.kind)?;
            if m.capacity == Bytes::ZERO {
                return Err(cx.err(&mspan, format!("memory `{name}.{mname}` has zero capacity"), "give it a capacity such as \"8 GiB\""));
            }
            // Capacities are summed (per node, per cluster, in plans): kept far from u64's end.
            if m.capacity > MAX_CAPACITY {
                return Err(cx.err(
                    &mspan,
                    format!("memory `{name}.{mname}` has a capacity of {}, more than {MAX_CAPACITY}", m.capacity),
                    "give it a real capacity such as \"8 GiB\"",
                ));
            }
            mems.insert(mname.clone(), memories.len());
            memories.push(MemorySpec {
                name: format!("{name}.{mname}"),
                node: ni,
                kind: m.kind.get_ref().clone(),
                props: cx.registry.memory_props(m.kind.get_ref()).unwrap_or_default(),
                capacity: m.capacity,
                holds: m.holds.clone(),
                span: mspan,
            });
        }
        for (mname, tags) in &node.holds {
            let Some(&mi) = mems.get(mname) else {
                return Err(cx.err(
                    &tags.span(),
                    format!("node `{name}` holds data on `{mname}`, which it does not have"),
                    format!("name one of its memories: {}", mems.keys().cloned().collect::<Vec<_>>().join(", ")),
                ));
            };
            for t in tags.get_ref() {
                if !memories[mi].holds.contains(t) {
                    memories[mi].holds.push(t.clone());
                }
            }
        }

        let all_computes: Vec<&Spanned<RawCompute>> = template.compute.iter().chain(node.compute.iter()).collect();
        let mut seen = BTreeMap::new();
        for c in all_computes {
            let cspan = c.span();
            let c = c.get_ref();
            let cname = c.name.get_ref();
            if seen.insert(cname.clone(), ()).is_some() {
                return Err(cx.err(&c.name.span(), format!("node `{name}` has two compute entries named `{cname}`"), "rename one of them"));
            }
            cx.check_backend(Role::Compute, &c.backend)?;
            let Some(&mi) = mems.get(c.memory.get_ref()) else {
                return Err(cx.err(
                    &c.memory.span(),
                    format!("compute device `{name}.{cname}` is attached to memory `{}`, which node `{name}` does not have", c.memory.get_ref()),
                    if mems.is_empty() {
                        "a compute device needs a memory device: add a [[...memory]] entry to this node".to_string()
                    } else {
                        format!("attach it to one of: {}", mems.keys().cloned().collect::<Vec<_>>().join(", "))
                    },
                ));
            };
            let count = *c.count.get_ref();
            if count == 0 {
                return Err(cx.err(&c.count.span(), "`count` is 0", "remove the entry or give a count of at least 1"));
            }
            if count > MAX_COUNT {
                return Err(cx.err(
                    &c.count.span(),
                    format!("`count` is {count}, more devices than one entry may have ({MAX_COUNT})"),
                    "describe so many devices as several node types or nodes",
                ));
            }
            let kinds = match (&c.kinds, &c.not_kinds) {
                (Some(_), Some(n)) => {
                    return Err(cx.err(
                        &n.span(),
                        format!("compute entry `{name}.{cname}` has both `kinds` and `not_kinds`"),
                        "keep one: `kinds` lists the job kinds it runs, `not_kinds` those it never runs",
                    ));
                }
                (Some(k), None) => KindFilter::Only(k.get_ref().clone(), k.span()),
                (None, Some(n)) => KindFilter::Not(n.get_ref().clone(), n.span()),
                (None, None) => KindFilter::All,
            };
            for i in 0..count {
                let dname = if count == 1 { format!("{name}.{cname}") } else { format!("{name}.{cname}{i}") };
                computes.push(ComputeSpec {
                    name: dname,
                    node: ni,
                    backend: c.backend.get_ref().clone(),
                    class: c.class.clone(),
                    memory: mi,
                    span: cspan.clone(),
                    kinds: kinds.clone(),
                });
            }
        }

        let all_channels: Vec<&Spanned<RawChannel>> = template.channel.iter().chain(node.channel.iter()).collect();
        for ch in all_channels {
            let lookup = |end: &Spanned<String>| {
                mems.get(end.get_ref()).copied().ok_or_else(|| {
                    cx.err(
                        &end.span(),
                        format!("channel end `{}` is not a memory of node `{name}`", end.get_ref()),
                        format!(
                            "use one of: {} (channels between nodes go in a top-level [[channel]] or a [[network]])",
                            mems.keys().cloned().collect::<Vec<_>>().join(", ")
                        ),
                    )
                })
            };
            let (from, to) = (lookup(&ch.get_ref().from)?, lookup(&ch.get_ref().to)?);
            push_channel(&cx, &mut channels, &memories, ch, from, to, vec![])?;
        }
        node_mems.push(mems);
    }

    for net in &raw.network {
        let net_span = net.span();
        let net = net.get_ref();
        cx.check_backend(Role::Channel, &net.kind)?;
        let members: Vec<(usize, Range<usize>)> = match &net.nodes {
            Some(list) => {
                let mut v = Vec::new();
                for n in list {
                    let Some(&ni) = node_index.get(n.get_ref()) else {
                        return Err(cx.err(
                            &n.span(),
                            format!("network `{}` names unknown node `{}`", net.name, n.get_ref()),
                            "add the [[node]] or fix the name",
                        ));
                    };
                    v.push((ni, n.span()));
                }
                v
            }
            None => (0..nodes.len()).map(|i| (i, net_span.clone())).collect(),
        };
        let mut ends = Vec::new();
        for (ni, span) in &members {
            let node = &nodes[*ni];
            let Some(&mi) = node_mems[*ni].get(net.attach.get_ref()) else {
                return Err(cx.err(
                    span,
                    format!("network `{}` attaches to `{}`, which node `{}` does not have", net.name, net.attach.get_ref(), node.name),
                    "give the node that memory or leave it out of `nodes`",
                ));
            };
            let Some(nic) = node.nic else {
                return Err(cx.err(
                    span,
                    format!("node `{}` is on network `{}` but has no `nic` rate", node.name, net.name),
                    "set `nic = \"1 Gbit/s\"` on the node or its type",
                ));
            };
            let out = links.len();
            links.push(LinkSpec { name: format!("{}.nic.out", node.name), bandwidth: nic });
            links.push(LinkSpec { name: format!("{}.nic.in", node.name), bandwidth: nic });
            ends.push((mi, nic, out, out + 1));
        }
        for (i, a) in ends.iter().enumerate() {
            for (j, b) in ends.iter().enumerate() {
                if i == j {
                    continue;
                }
                let bw = if a.1.0 < b.1.0 { a.1 } else { b.1 };
                channels.push(ChannelSpec {
                    name: format!("{}->{}", memories[a.0].name, memories[b.0].name),
                    from: a.0,
                    to: b.0,
                    kind: net.kind.get_ref().clone(),
                    latency: net.latency,
                    bandwidth: bw,
                    links: vec![a.2, b.3],
                    span: net_span.clone(),
                });
            }
        }
    }

    for ch in &raw.channel {
        let lookup = |end: &Spanned<String>| {
            memories.iter().position(|m| &m.name == end.get_ref()).ok_or_else(|| {
                cx.err(
                    &end.span(),
                    format!("channel end `{}` is not a memory device", end.get_ref()),
                    "write it as `node.memory`, naming a memory the node has",
                )
            })
        };
        let (from, to) = (lookup(&ch.get_ref().from)?, lookup(&ch.get_ref().to)?);
        push_channel(&cx, &mut channels, &memories, ch, from, to, vec![])?;
    }

    let mut seen_ch: HashMap<&str, ()> = HashMap::new();
    for c in &channels {
        if seen_ch.insert(&c.name, ()).is_some() {
            return Err(cx.err(&c.span, format!("two channels `{}`", c.name), "keep one channel per direction between two memories"));
        }
    }

    if computes.is_empty() {
        return Err(cx.err(
            &(0..0),
            "the cluster has no compute device",
            "add a [[node]] with a `compute` entry (see specs/clusters/workstation.toml)",
        ));
    }

    let exec = raw.timing.exec.iter().map(|e| exec_spec(&cx, e)).collect::<Result<Vec<_>, _>>()?;
    let truth_exec = raw.truth.exec.iter().map(|e| exec_spec(&cx, e)).collect::<Result<Vec<_>, _>>()?;
    let mut scale = Vec::new();
    for s in &raw.truth.scale {
        let v = s.get_ref();
        if !(v.factor.is_finite() && v.factor > 0.0) {
            return Err(cx.err(&s.span(), format!("scale factor {} is not a positive number", v.factor), "use a factor such as 1.5"));
        }
        if v.class.is_none() && v.device.is_none() && v.channel.is_none() {
            return Err(cx.err(&s.span(), "a scale entry names nothing to scale", "set `class`, `device` or `channel`"));
        }
        scale.push(ScaleSpec { class: v.class.clone(), device: v.device.clone(), channel: v.channel.clone(), factor: v.factor });
    }
    if !(raw.truth.noise.is_finite() && raw.truth.noise >= 0.0) {
        return Err(cx.err(&(0..0), "truth.noise must be a number ≥ 0", "e.g. `noise = 0.05` for about 5% spread"));
    }

    let mut speeds = Vec::new();
    for s in &raw.timing.speed {
        let v = s.get_ref();
        if !(v.factor.is_finite() && v.factor > 0.0) {
            return Err(cx.err(
                &s.span(),
                format!("speed factor {} of class `{}` is not a positive number", v.factor, v.class),
                "use a factor such as 30 (thirty times the reference core)",
            ));
        }
        if !computes.iter().any(|c| c.class == v.class) {
            let classes: std::collections::BTreeSet<&str> = computes.iter().map(|c| c.class.as_str()).collect();
            return Err(cx.err(
                &s.span(),
                format!("speed for class `{}`, which no compute device has", v.class),
                format!("use one of: {}", classes.into_iter().collect::<Vec<_>>().join(", ")),
            ));
        }
        speeds.push((v.class.clone(), v.factor));
    }

    check_reachability(&cx, &memories, &computes, &channels)?;

    let mut backend_options = BTreeMap::new();
    for (name, table) in raw.backend {
        if !registry.takes_options(name.get_ref()) {
            return Err(cx.err(
                &name.span(),
                format!("options for unknown backend `{}`", name.get_ref()),
                format!("use one of: {}", registry.option_names().join(", ")),
            ));
        }
        if let Some(b) = registry.backend(name.get_ref()) {
            b.check_options(&table).map_err(|e| cx.err(&name.span(), e, format!("fix the [backend.{}] table", name.get_ref())))?;
        }
        backend_options.insert(name.into_inner(), table);
    }

    Ok(ClusterSpec {
        name: raw.name.unwrap_or_else(|| source.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()),
        nodes,
        memories,
        computes,
        channels,
        links,
        exec,
        speeds,
        truth: TruthSpec { noise: raw.truth.noise, seed: raw.truth.seed, exec: truth_exec, scale },
        backend_options,
        source,
    })
}

fn push_channel(
    cx: &Ctx<'_>,
    channels: &mut Vec<ChannelSpec>,
    memories: &[MemorySpec],
    ch: &Spanned<RawChannel>,
    from: usize,
    to: usize,
    links: Vec<usize>,
) -> Result<(), SpecError> {
    let span = ch.span();
    let c = ch.get_ref();
    cx.check_backend(Role::Channel, &c.kind)?;
    if from == to {
        return Err(cx.err(&c.to.span(), format!("channel from `{}` to itself", memories[from].name), "a channel joins two different memories"));
    }
    let mut add = |a: usize, b: usize| {
        channels.push(ChannelSpec {
            name: format!("{}->{}", memories[a].name, memories[b].name),
            from: a,
            to: b,
            kind: c.kind.get_ref().clone(),
            latency: c.latency,
            bandwidth: c.bandwidth,
            links: links.clone(),
            span: span.clone(),
        })
    };
    add(from, to);
    if c.duplex {
        add(to, from);
    }
    Ok(())
}

fn exec_spec(cx: &Ctx<'_>, e: &Spanned<RawExec>) -> Result<ExecSpec, SpecError> {
    let span = e.span();
    let r = e.get_ref();
    let mut per_byte = Vec::new();
    for rate in &r.rate {
        let v = match rate {
            RawRate::Number(x) if *x == 0.0 => 0.0,
            RawRate::Number(x) if x.is_finite() && *x > 0.0 => 1.0 / x,
            RawRate::Text(t) if matches!(t.trim(), "0" | "inf" | "none") => 0.0,
            RawRate::Text(t) => match t.parse::<BytesPerSec>() {
                Ok(bw) => 1.0 / bw.0,
                Err(m) => {
                    return Err(cx.err(
                        &span,
                        format!("bad rate in exec entry for `{}`/`{}`: {m}", r.class, r.kind),
                        "write rates like \"40 MB/s\", or \"0\" for an input that adds no time",
                    ));
                }
            },
            RawRate::Number(x) => {
                return Err(cx.err(&span, format!("bad rate {x} for `{}`/`{}`", r.class, r.kind), "rates are positive bytes per second, or 0"));
            }
        };
        per_byte.push(v);
    }
    if let Some(x) = r.per_sqrt_byte.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(cx.err(
            &span,
            format!("bad per_sqrt_byte {x} for `{}`/`{}`", r.class, r.kind),
            "per_sqrt_byte holds seconds per square-root byte, 0 or more, one per input",
        ));
    }
    let params = ExecParams { setup: r.setup, per_byte, per_sqrt_byte: r.per_sqrt_byte.clone() };
    Ok(ExecSpec { class: r.class.clone(), kind: r.kind.clone(), params, span })
}

/// Every data set held somewhere must be able to reach every compute device's memory.
fn check_reachability(cx: &Ctx<'_>, memories: &[MemorySpec], computes: &[ComputeSpec], channels: &[ChannelSpec]) -> Result<(), SpecError> {
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); memories.len()];
    for c in channels {
        out[c.from].push(c.to);
    }
    let mut tags: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, m) in memories.iter().enumerate() {
        for h in &m.holds {
            tags.entry(h).or_default().push(i);
        }
    }
    for (tag, holders) in tags {
        let mut seen = vec![false; memories.len()];
        let mut q: VecDeque<usize> = holders.iter().copied().collect();
        for &h in &holders {
            seen[h] = true;
        }
        while let Some(v) = q.pop_front() {
            for &w in &out[v] {
                if !seen[w] {
                    seen[w] = true;
                    q.push_back(w);
                }
            }
        }
        if let Some(c) = computes.iter().find(|c| !seen[c.memory]) {
            let mem = &memories[c.memory];
            let from: Vec<&str> = holders.iter().map(|&h| memories[h].name.as_str()).collect();
            return Err(cx.err(
                &mem.span,
                format!("data `{tag}` (held on {}) can never reach memory `{}`, which compute device `{}` uses", from.join(", "), mem.name, c.name),
                format!("add a channel into `{}` from a memory that `{tag}` can reach", mem.name),
            ));
        }
    }
    Ok(())
}
