//! Calibration: measure what jobs and transfers really take on this machine, fit the linear
//! timing model to it by least squares, and write a cluster spec that carries the fit.
//!
//! E-job measurements come from real-clock runs of the app (which alone knows how to make
//! jobs of several sizes): [`Samples::add_run`] takes them from a run's schedule. Channels
//! are probed directly ([`probe_channels`]): blocks of several sizes moved over each opened
//! channel, the ones out of a file-backed memory as extents of a scratch file.

use crate::backend::{Event, Role, TransferWork};
use crate::data::{DataId, Payload};
use crate::dcg::Dcg;
use crate::exec::open::Opener;
use crate::ondisk::{LoadFn, OnDisk};
use crate::registry::Registry;
use crate::schedule::Schedule;
use crate::timing::fit::{self, Sample, Weighting};
use crate::timing::{ChannelParams, ExecParams, Terms};
use crate::units::{Bytes, BytesPerSec, Seconds};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;

/// Measurements by (device class, job kind) and by channel name.
#[derive(Debug, Default, Clone)]
pub struct Samples {
    pub exec: BTreeMap<(String, String), Vec<Sample>>,
    pub channels: BTreeMap<String, Vec<Sample>>,
}

impl Samples {
    /// Every E-job and T-job that ran in `schedule` (a run on `dcg` with kinds named
    /// `kinds`), with its input sizes and measured time.
    pub fn add_run(&mut self, dcg: &Dcg, kinds: &[String], schedule: &Schedule) {
        for e in &schedule.execs {
            if let Some(at) = e.actual {
                let class = dcg.class_name(dcg.compute(e.device).class).to_string();
                let x = e.sizes.iter().map(|s| s.as_f64()).collect();
                self.exec.entry((class, kinds[e.kind.index()].clone())).or_default().push(Sample { x, y: (at.end - at.start).0 });
            }
        }
        for t in &schedule.transfers {
            if let Some(at) = t.actual {
                let name = dcg.channel(t.chan).name.clone();
                self.channels.entry(name).or_default().push(Sample { x: vec![t.size.as_f64()], y: (at.end - at.start).0 });
            }
        }
    }
}

/// Moves `reps` blocks of each size over every channel of `dcg` whose backends (its own and
/// its endpoints') are live, recording each time; `options` are the spec's backend options.
/// Blocks out of a file-backed memory are extents of a file written in `scratch` (and
/// removed after).
pub fn probe_channels(
    dcg: &Dcg,
    registry: &Registry,
    options: &BTreeMap<String, toml::Table>,
    sizes: &[Bytes],
    reps: usize,
    scratch: &Path,
    into: &mut Samples,
) -> Result<(), String> {
    let max = sizes.iter().map(|s| s.0).max().unwrap_or(0);
    let file = scratch.join(format!("kairos-calibrate-{}.bin", std::process::id()));
    let mut wrote = false;
    let result = (|| {
        for c in dcg.chan_ids() {
            let ch = dcg.channel(c);
            let live = |role: Role, name: &str| registry.backend_for(role, name).is_some();
            if !(live(Role::Channel, &ch.kind) && live(Role::Memory, &dcg.memory(ch.from).kind) && live(Role::Memory, &dcg.memory(ch.to).kind)) {
                continue;
            }
            let mut opener = Opener::new(dcg, registry, options);
            let (from, to) = (opener.memory(ch.from).map_err(|e| e.to_string())?, opener.memory(ch.to).map_err(|e| e.to_string())?);
            let (tx, rx) = crossbeam::channel::unbounded();
            let mut unit = opener.channel(c, from.as_ref(), to.as_ref(), tx).map_err(|e| e.to_string())?;
            let from_disk = dcg.memory(ch.from).props.file_backed;
            if from_disk && !wrote {
                // Distinct bytes per extent, so no two reads share pages.
                let per = max as usize;
                let mut f = std::fs::File::create(&file).map_err(|e| format!("{}: {e}", file.display()))?;
                let chunk: Vec<u8> = (0..1 << 20).map(|i: u32| (i.wrapping_mul(2654435761) >> 11) as u8).collect();
                let mut left = per * reps;
                while left > 0 {
                    let n = left.min(chunk.len());
                    f.write_all(&chunk[..n]).map_err(|e| format!("{}: {e}", file.display()))?;
                    left -= n;
                }
                f.sync_all().map_err(|e| format!("{}: {e}", file.display()))?;
                wrote = true;
            }
            for &size in sizes {
                for r in 0..reps {
                    let payload: Payload = if from_disk {
                        let load: LoadFn = Arc::new(|rd: &mut dyn Read| {
                            let mut v = Vec::new();
                            rd.read_to_end(&mut v).map_err(|e| e.to_string())?;
                            Ok(Arc::new(v) as Payload)
                        });
                        Arc::new(OnDisk { path: file.clone(), offset: (r as u64) * max, len: size.0, load })
                    } else {
                        Arc::new(vec![0u8; size.0 as usize])
                    };
                    unit.submit(TransferWork { transfer: r as u32, data: DataId(0), size, payload });
                    match rx.recv().map_err(|e| e.to_string())? {
                        Event::Transfer { payload: Err(e), .. } => return Err(format!("{}: {e}", ch.name)),
                        Event::Transfer { started, ended, .. } => into
                            .channels
                            .entry(ch.name.clone())
                            .or_default()
                            .push(Sample { x: vec![size.as_f64()], y: (ended - started).as_secs_f64() }),
                        Event::Exec { .. } => return Err("a channel reported an E-job".into()),
                    }
                }
            }
        }
        Ok(())
    })();
    if wrote {
        let _ = std::fs::remove_file(&file);
    }
    result
}

/// Fewest samples for which the square-root terms are tried.
const SQRT_MIN_SAMPLES: usize = 24;
/// How much lower the loss must be for the square-root terms to be kept.
const SQRT_GAIN: f64 = 0.9;

/// Mean |ln(predicted / measured)|: the error of a fit as a factor, the same whichever way
/// it is off, so neither a 10 µs job nor a 10 ms one dominates.
fn log_loss(samples: &[Sample], coef: &[f64]) -> f64 {
    let l: Vec<f64> = samples.iter().filter(|s| s.y > 0.0).map(|s| (fit::predict(coef, &s.x).max(1e-6 * s.y) / s.y).ln().abs()).collect();
    if l.is_empty() { 0.0 } else { l.iter().sum::<f64>() / l.len() as f64 }
}

/// The exec fit of one (class, kind). Residuals in seconds, over the square root of each
/// job's time or relative to it, whichever explains the samples better (by `log_loss`);
/// Eq. 2's line, or the line with square-root terms where those cut the loss by a tenth.
pub fn fit_exec(v: &[Sample]) -> Option<Fit<ExecParams>> {
    let dims = v.iter().map(|x| x.x.len()).max().unwrap_or(0);
    let with = |terms: Terms| -> Option<(ExecParams, f64, (f64, f64))> {
        let xs: Vec<Sample> = v.iter().map(|s| Sample { x: terms.features(&s.x), y: s.y }).collect();
        let n = xs.iter().map(|s| s.x.len()).max().unwrap_or(0);
        [Weighting::Absolute, Weighting::Proportional, Weighting::Relative]
            .into_iter()
            .filter_map(|w| fit::robust_fit_weighted(&xs, n, w))
            .map(|c| (ExecParams::from_coef(&c, dims), log_loss(&xs, &c), errors(&xs, &c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let mut best = with(Terms::Linear)?;
    if v.len() >= SQRT_MIN_SAMPLES
        && let Some(sq) = with(Terms::WithSqrt)
        && !sq.0.is_linear()
        && sq.1 <= SQRT_GAIN * best.1
    {
        best = sq;
    }
    let (params, _, (median_rel_error, p90_rel_error)) = best;
    Some(Fit { params, samples: v.len(), median_rel_error, p90_rel_error, bytes: range(v) })
}

/// A fitted constant set and how well it explains its samples.
#[derive(Debug, Clone)]
pub struct Fit<P> {
    pub params: P,
    pub samples: usize,
    /// Median and 90th percentile of |predicted − measured| / measured.
    pub median_rel_error: f64,
    pub p90_rel_error: f64,
    /// Smallest and largest total input bytes measured.
    pub bytes: (f64, f64),
}

#[derive(Debug, Clone, Default)]
pub struct Fitted {
    pub exec: BTreeMap<(String, String), Fit<ExecParams>>,
    pub channels: BTreeMap<String, Fit<ChannelParams>>,
}

fn errors(samples: &[Sample], coef: &[f64]) -> (f64, f64) {
    fit::median_and_p90(&mut fit::rel_errors(samples, coef))
}

fn range(samples: &[Sample]) -> (f64, f64) {
    let tot = samples.iter().map(|s| s.x.iter().sum::<f64>());
    (tot.clone().fold(f64::INFINITY, f64::min), tot.fold(0.0, f64::max))
}

/// Least squares (robust, non-negative) per (class, kind) and per channel. Sets that cannot
/// determine their constants (too few samples, sizes that never vary) are left out.
///
/// Exec fits are chosen as [`fit_exec`] says; channels are fitted in seconds.
pub fn fit_all(s: &Samples) -> Fitted {
    let mut out = Fitted::default();
    for (key, v) in &s.exec {
        if let Some(f) = fit_exec(v) {
            out.exec.insert(key.clone(), f);
        }
    }
    for (name, v) in &s.channels {
        if let Some(c) = fit::robust_fit(v, 1)
            && c[1] > 0.0
        {
            let (median_rel_error, p90_rel_error) = errors(v, &c);
            let params = ChannelParams { latency: Seconds(c[0]), bandwidth: BytesPerSec(1.0 / c[1]) };
            out.channels.insert(name.clone(), Fit { params, samples: v.len(), median_rel_error, p90_rel_error, bytes: range(v) });
        }
    }
    out
}

impl Fitted {
    /// One line per fit, for people.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        for ((class, kind), f) in &self.exec {
            let rates: Vec<String> =
                f.params.per_byte.iter().map(|&k| if k > 0.0 { format!("{}", BytesPerSec(1.0 / k)) } else { "-".into() }).collect();
            let sqrt = if f.params.is_linear() {
                String::new()
            } else {
                let at: Vec<String> =
                    f.params.per_sqrt_byte.iter().map(|&k| if k > 0.0 { format!("{}", Seconds(k * 32.0)) } else { "-".into() }).collect();
                format!(" + [{}]·√KiB", at.join(", "))
            };
            s += &format!(
                "exec    {class:<10} {kind:<14} setup {:>10}  rate [{}]{sqrt}  {:>5} samples, {} to {}: median error {:.1}%, p90 {:.1}%\n",
                f.params.setup.to_string(),
                rates.join(", "),
                f.samples,
                Bytes(f.bytes.0 as u64),
                Bytes(f.bytes.1 as u64),
                100.0 * f.median_rel_error,
                100.0 * f.p90_rel_error
            );
        }
        for (name, f) in &self.channels {
            s += &format!(
                "channel {name:<25} latency {:>10}  bandwidth {:>12}  {:>4} samples, {} to {}: median error {:.1}%, p90 {:.1}%\n",
                f.params.latency.to_string(),
                f.params.bandwidth.to_string(),
                f.samples,
                Bytes(f.bytes.0 as u64),
                Bytes(f.bytes.1 as u64),
                100.0 * f.median_rel_error,
                100.0 * f.p90_rel_error
            );
        }
        s
    }

    /// The spec `text` (of cluster `dcg`) with the fit in it: each measured channel's
    /// latency and bandwidth replaced, and a `[[timing.exec]]` entry per (class, kind) in
    /// place of any there was. Comments of the original are not kept.
    pub fn apply_to_spec(&self, text: &str, dcg: &Dcg, header: &str) -> Result<String, String> {
        let mut doc: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let fitted = |from: &str, to: &str| {
            dcg.channels().iter().find(|c| {
                let (f, t) = (&dcg.memory(c.from).name, &dcg.memory(c.to).name);
                (f == from || f.ends_with(&format!(".{from}"))) && (t == to || t.ends_with(&format!(".{to}")))
            })
        };
        let patch = |channels: &mut toml::Value, node: Option<&str>| {
            let Some(list) = channels.as_array_mut() else { return };
            for ch in list {
                let (Some(from), Some(to)) = (ch.get("from").and_then(|v| v.as_str()), ch.get("to").and_then(|v| v.as_str())) else { continue };
                let (from, to) = match node {
                    Some(n) => (format!("{n}.{from}"), format!("{n}.{to}")),
                    None => (from.to_string(), to.to_string()),
                };
                let Some(c) = fitted(&from, &to) else { continue };
                if let (Some(f), Some(t)) = (self.channels.get(&c.name), ch.as_table_mut()) {
                    t.insert("latency".into(), toml::Value::String(format!("{} s", f.params.latency.0)));
                    t.insert("bandwidth".into(), toml::Value::String(format!("{} B/s", f.params.bandwidth.0.round())));
                }
            }
        };
        if let Some(nodes) = doc.get_mut("node").and_then(|n| n.as_array_mut()) {
            for node in nodes {
                let name = node.get("name").and_then(|v| v.as_str()).map(String::from);
                if let Some(ch) = node.get_mut("channel") {
                    patch(ch, name.as_deref());
                }
            }
        }
        if let Some(ch) = doc.get_mut("channel") {
            patch(ch, None);
        }
        let timing = doc.entry("timing").or_insert_with(|| toml::Value::Table(Default::default()));
        let timing = timing.as_table_mut().ok_or("`timing` is not a table")?;
        let mut exec: Vec<toml::Value> = timing
            .get("exec")
            .and_then(|e| e.as_array())
            .map(|a| {
                a.iter()
                    .filter(|e| {
                        let key = (e.get("class").and_then(|v| v.as_str()).unwrap_or(""), e.get("kind").and_then(|v| v.as_str()).unwrap_or(""));
                        !self.exec.keys().any(|(c, k)| (c.as_str(), k.as_str()) == key)
                    })
                    .cloned()
                    .collect()
            })
            .unwrap_or_default();
        for ((class, kind), f) in &self.exec {
            let mut t = toml::Table::new();
            t.insert("class".into(), class.clone().into());
            t.insert("kind".into(), kind.clone().into());
            t.insert("setup".into(), format!("{} s", f.params.setup.0).into());
            let rates: Vec<toml::Value> = f
                .params
                .per_byte
                .iter()
                .map(|&k| if k > 0.0 { toml::Value::String(format!("{} B/s", (1.0 / k).round())) } else { 0.0.into() })
                .collect();
            t.insert("rate".into(), toml::Value::Array(rates));
            if !f.params.is_linear() {
                t.insert("per_sqrt_byte".into(), toml::Value::Array(f.params.per_sqrt_byte.iter().map(|&k| k.into()).collect()));
            }
            exec.push(toml::Value::Table(t));
        }
        timing.insert("exec".into(), toml::Value::Array(exec));
        let body = toml::to_string(&doc).map_err(|e| e.to_string())?;
        Ok(format!("{header}{body}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs(f: impl Fn(f64) -> f64) -> Vec<Sample> {
        // Sizes over four decades, each measured twice, ±5% apart (a noisy machine).
        (0..40).map(|i| 10f64.powf(2.0 + i as f64 / 10.0)).flat_map(|x| [0.95, 1.05].map(|k| Sample { x: vec![x], y: k * f(x) })).collect()
    }

    #[test]
    fn a_cost_that_is_a_line_is_fitted_as_one() {
        let f = fit_exec(&jobs(|x| 1e-5 + 1e-9 * x)).unwrap();
        assert!(f.params.is_linear(), "{:?}", f.params);
        assert!((f.params.per_byte[0] / 1e-9 - 1.0).abs() < 0.05, "{:?}", f.params);
        assert!(f.median_rel_error <= 0.06, "{}", f.median_rel_error);
    }

    #[test]
    fn a_cost_that_bends_gets_its_square_root_term() {
        // Per byte cheaper the more bytes (a working set that warms over the batch).
        let v = jobs(|x| 1e-9 * x + 1e-7 * x.sqrt());
        let f = fit_exec(&v).unwrap();
        assert!(!f.params.is_linear(), "{:?}", f.params);
        assert!(f.median_rel_error <= 0.06 && f.p90_rel_error <= 0.06, "{} / {}", f.median_rel_error, f.p90_rel_error);
        let line = fit::robust_fit(&v, 1).unwrap();
        let (med, _) = errors(&v, &line);
        assert!(med > 2.0 * f.median_rel_error, "the line fits as well: {med}");
    }
}
