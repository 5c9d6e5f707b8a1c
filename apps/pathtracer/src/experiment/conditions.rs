//! Adversarial conditions for the stability experiment (`sweep.param = "condition"`), each
//! a change to the cluster, the run options or the camera:
//!
//! ```toml
//! [[conditions]]
//! name = "one node 10x slower"
//! slow_node = "A1"        # devices whose names start with this run `slow_factor` times slower
//! slow_factor = 10        #   than the planning model says, from the start
//! # model_scale = 1.5     # every planning constant times this (the model off by +50%)
//! # slow_channel = "A1.ram->" ; channel_factor = 100 ; channel_at = 0.5
//! #                       # channels starting so drop to 1/factor of their rate at 0.5 s
//! # zoom = 40             # the camera's field of view narrowed 40 times: primary rays in one block
//! # memory_blocks = 2     # every memory but disks holds only this many of the largest block
//! # horizon = 0.001       # the planning horizon k, in seconds
//! ```

use crate::camera::Camera;
use kairos_runtime::{ClusterSpec, Fault, RunOptions, Seconds};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    pub name: String,
    pub model_scale: Option<f64>,
    pub slow_node: Option<String>,
    pub slow_factor: Option<f64>,
    pub slow_channel: Option<String>,
    pub channel_factor: Option<f64>,
    pub channel_at: Option<f64>,
    pub zoom: Option<f32>,
    pub memory_blocks: Option<f64>,
    pub horizon: Option<f64>,
}

impl Condition {
    /// Checks the figures; errors say which condition and field.
    pub fn check(&self) -> Result<(), String> {
        let positive = |what: &str, v: Option<f64>| match v {
            Some(x) if !(x > 0.0 && x.is_finite()) => Err(format!("condition `{}`: `{what}` = {x} is not a positive number", self.name)),
            _ => Ok(()),
        };
        positive("model_scale", self.model_scale)?;
        positive("slow_factor", self.slow_factor)?;
        positive("channel_factor", self.channel_factor)?;
        positive("memory_blocks", self.memory_blocks)?;
        positive("horizon", self.horizon)?;
        positive("zoom", self.zoom.map(f64::from))?;
        if self.channel_at.is_some_and(|t| !(t >= 0.0 && t.is_finite())) {
            return Err(format!("condition `{}`: `channel_at` is not a time in seconds", self.name));
        }
        if self.slow_factor.is_some() && self.slow_node.is_none() {
            return Err(format!("condition `{}`: `slow_factor` needs `slow_node`", self.name));
        }
        if (self.channel_factor.is_some() || self.channel_at.is_some()) && self.slow_channel.is_none() {
            return Err(format!("condition `{}`: `channel_factor` and `channel_at` need `slow_channel`", self.name));
        }
        Ok(())
    }

    /// The cluster and camera under this condition; `opts` gets its faults, model and
    /// horizon. `largest_block` is the largest block's declared bytes.
    pub fn apply(&self, cluster: &ClusterSpec, opts: &mut RunOptions, camera: &Camera, largest_block: u64) -> Result<(ClusterSpec, Camera), String> {
        let mut cluster = cluster.clone();
        if let Some(k) = self.model_scale {
            opts.model_scale = k;
        }
        if let Some(h) = self.horizon {
            opts.sched.horizon = Seconds(h);
        }
        if let Some(prefix) = &self.slow_node {
            let factor = self.slow_factor.unwrap_or(10.0);
            if !cluster.computes.iter().any(|c| c.name.starts_with(prefix.as_str())) {
                return Err(format!("condition `{}`: no device of `{}` starts with `{prefix}`", self.name, cluster.name));
            }
            opts.faults.push((Seconds::ZERO, Fault::SlowDevice { prefix: prefix.clone(), factor }));
        }
        if let Some(prefix) = &self.slow_channel {
            if !cluster.channels.iter().any(|c| c.name.starts_with(prefix.as_str())) {
                return Err(format!("condition `{}`: no channel of `{}` starts with `{prefix}`", self.name, cluster.name));
            }
            let at = Seconds(self.channel_at.unwrap_or(0.0));
            opts.faults.push((at, Fault::SlowChannel { prefix: prefix.clone(), factor: self.channel_factor.unwrap_or(100.0) }));
        }
        if let Some(n) = self.memory_blocks {
            let cap = (n * largest_block as f64).ceil() as u64;
            for m in cluster.memories.iter_mut().filter(|m| m.kind != "disk") {
                m.capacity = kairos_runtime::units::Bytes(cap.min(m.capacity.0));
            }
        }
        let camera = match self.zoom {
            Some(z) => camera.zoomed(z).map_err(|e| format!("condition `{}`: {e}", self.name))?,
            None => camera.clone(),
        };
        Ok((cluster, camera))
    }
}
