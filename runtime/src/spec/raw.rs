//! The TOML shapes of a cluster spec, exactly as a person writes them. `resolve.rs` turns
//! them into a flat, validated [`ClusterSpec`](super::ClusterSpec).

use crate::units::{Bytes, BytesPerSec, Seconds};
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpec {
    pub name: Option<String>,
    #[serde(default)]
    pub node_types: BTreeMap<String, Spanned<RawNodeType>>,
    #[serde(default)]
    pub node: Vec<Spanned<RawNode>>,
    #[serde(default)]
    pub network: Vec<Spanned<RawNetwork>>,
    /// Channels between memories of different nodes, endpoints written `node.memory`.
    #[serde(default)]
    pub channel: Vec<Spanned<RawChannel>>,
    #[serde(default)]
    pub timing: RawTiming,
    #[serde(default)]
    pub truth: RawTruth,
    /// Options per backend, by the backend's name: `[backend.wgpu] adapter = "llvmpipe"`.
    #[serde(default)]
    pub backend: BTreeMap<Spanned<String>, toml::Table>,
}

#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNodeType {
    /// NIC rate, each direction. Needed by nodes on a `[[network]]`.
    pub nic: Option<BytesPerSec>,
    #[serde(default)]
    pub memory: Vec<Spanned<RawMemory>>,
    #[serde(default)]
    pub compute: Vec<Spanned<RawCompute>>,
    #[serde(default)]
    pub channel: Vec<Spanned<RawChannel>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNode {
    pub name: Spanned<String>,
    #[serde(rename = "type")]
    pub ty: Option<Spanned<String>>,
    pub nic: Option<BytesPerSec>,
    #[serde(default)]
    pub memory: Vec<Spanned<RawMemory>>,
    #[serde(default)]
    pub compute: Vec<Spanned<RawCompute>>,
    #[serde(default)]
    pub channel: Vec<Spanned<RawChannel>>,
    /// Data sets held at the start, by memory name: `holds = { disk = ["scene"] }`.
    #[serde(default)]
    pub holds: BTreeMap<String, Spanned<Vec<String>>>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMemory {
    pub name: Spanned<String>,
    pub kind: Spanned<String>,
    pub capacity: Bytes,
    #[serde(default)]
    pub holds: Vec<String>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCompute {
    pub name: Spanned<String>,
    pub backend: Spanned<String>,
    pub class: String,
    #[serde(default = "one")]
    pub count: Spanned<u32>,
    pub memory: Spanned<String>,
    /// Only these job kinds run here (default: every kind the backend has a kernel for).
    #[serde(default)]
    pub kinds: Option<Spanned<Vec<String>>>,
    /// These job kinds never run here.
    #[serde(default)]
    pub not_kinds: Option<Spanned<Vec<String>>>,
}

fn one() -> Spanned<u32> {
    Spanned::new(0..0, 1)
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawChannel {
    pub from: Spanned<String>,
    pub to: Spanned<String>,
    pub kind: Spanned<String>,
    pub latency: Seconds,
    pub bandwidth: BytesPerSec,
    /// Also add the channel in the other direction, with the same figures.
    #[serde(default)]
    pub duplex: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNetwork {
    pub name: String,
    /// The memory, by name, of each member node that the network connects.
    pub attach: Spanned<String>,
    /// Member nodes; all nodes when absent.
    pub nodes: Option<Vec<Spanned<String>>>,
    pub kind: Spanned<String>,
    pub latency: Seconds,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTiming {
    #[serde(default)]
    pub exec: Vec<Spanned<RawExec>>,
    /// Relative speed of a device class against the reference core the app's default job
    /// costs are given for: exec time = default / factor, where no exec entry says otherwise.
    #[serde(default)]
    pub speed: Vec<Spanned<RawSpeed>>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpeed {
    pub class: String,
    pub factor: f64,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawExec {
    pub class: String,
    pub kind: String,
    pub setup: Seconds,
    /// Per input: the bytes per second at which that input is processed (`"0"` or absent
    /// entries: the input does not add time). `T = setup + Σ |w_i| / rate_i`.
    #[serde(default)]
    pub rate: Vec<RawRate>,
    /// Per input: seconds per √byte, the part of the cost that grows as the square root of
    /// the input (what `kairos calibrate` writes where the data shows it). Absent: none.
    #[serde(default)]
    pub per_sqrt_byte: Vec<f64>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(untagged)]
pub(super) enum RawRate {
    Number(f64),
    Text(String),
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTruth {
    /// Relative spread of the log-normal noise on every duration (0.05 = about 5%).
    #[serde(default)]
    pub noise: f64,
    #[serde(default)]
    pub seed: u64,
    /// Ground-truth exec constants; where a (class, kind) is absent the planning model's hold.
    #[serde(default)]
    pub exec: Vec<Spanned<RawExec>>,
    /// Ground truth = the above × factor, for devices whose name starts with `device` or
    /// whose class is `class`, and for channels whose name starts with `channel`.
    #[serde(default)]
    pub scale: Vec<Spanned<RawScale>>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScale {
    pub class: Option<String>,
    pub device: Option<String>,
    pub channel: Option<String>,
    pub factor: f64,
}
