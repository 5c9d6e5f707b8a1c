//! `kind = "efficiency"`: speed against accuracy beside Mitsuba 3 on this machine. Each
//! scene (a Mitsuba 3 XML file both renderers read) is rendered at each spp by Mitsuba and by
//! kairos (each kernel named), one after the other, timing the whole process (start, scene
//! load and render) of each; the error is relMSE against a Mitsuba reference at
//! `reference_spp`, kept in `DIR/ref/` and reused. Efficiency is 1 / (wall time × relMSE),
//! as `../shared/bench/efficiency-vs-mitsuba.sh` computes it. An experiment file:
//!
//! ```toml
//! kind = "efficiency"
//! name = "efficiency"
//! title = "relMSE against wall time beside Mitsuba 3"
//! scenes = ["../../scenes/cbox/cbox.xml"]   # relative to the file
//! spp = [16, 64, 256]
//! reference_spp = 16384
//! repeats = 1
//! kernels = ["obvhs"]                       # kairos's kernels to run ("embree" needs that build)
//! defines = { res = "64" }                  # the scenes' <default>s, set for both renderers
//! ```

use super::chart;
use crate::kernel::Tracer;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EfficiencySpec {
    pub kind: String,
    pub name: String,
    pub title: String,
    pub scenes: Vec<String>,
    pub spp: Vec<u32>,
    #[serde(default = "reference_spp")]
    pub reference_spp: u32,
    #[serde(default = "one")]
    pub repeats: u32,
    #[serde(default = "obvhs")]
    pub kernels: Vec<Tracer>,
    /// Values for the scenes' `<default name=...>` parameters, given to both renderers.
    #[serde(default)]
    pub defines: std::collections::BTreeMap<String, String>,
    /// The Python that has `mitsuba` (pip package `mitsuba==3.9.1`).
    #[serde(default = "python")]
    pub python: String,
}

fn reference_spp() -> u32 {
    16384
}
fn one() -> u32 {
    1
}
fn obvhs() -> Vec<Tracer> {
    vec![Tracer::Obvhs]
}
fn python() -> String {
    "python3".into()
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EfficiencyRun {
    pub scene: String,
    /// `mitsuba` or `kairos <kernel>`.
    pub renderer: String,
    pub spp: u32,
    pub repeat: u32,
    pub seed: u32,
    /// The whole process: start, scene load, render, image written.
    pub wall_s: f64,
    pub rel_mse: f64,
    /// 1 / (wall_s × rel_mse).
    pub efficiency: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Ratio {
    pub scene: String,
    pub spp: u32,
    pub renderer: String,
    /// Its mean efficiency over Mitsuba's, at this spp.
    pub over_mitsuba: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EfficiencyResults {
    pub schema: u32,
    pub experiment: String,
    pub title: String,
    pub reference_spp: u32,
    /// The Mitsuba variant that rendered (`llvm_ad_rgb` where Debian's libLLVM is found).
    pub mitsuba_variant: String,
    pub cores: usize,
    pub runs: Vec<EfficiencyRun>,
    pub ratios: Vec<Ratio>,
}

/// Whether `path` is an efficiency experiment (`kind = "efficiency"`).
pub fn is_efficiency(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
        .is_some_and(|t| t.get("kind").and_then(|k| k.as_str()) == Some("efficiency"))
}

fn err(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", path.display())
}

pub fn load(path: &Path) -> Result<EfficiencySpec, String> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let spec: EfficiencySpec = toml::from_str(&text).map_err(|e| {
        let place = e.span().map_or_else(|| "file".to_string(), |s| crate::input_error::line_col(&text, s.start));
        format!("{}: {place}: {}\n  help: see specs/experiments/efficiency.toml", path.display(), e.message().trim())
    })?;
    if spec.kind != "efficiency" {
        return Err(err(path, format!("kind `{}` is not `efficiency`", spec.kind)));
    }
    if spec.scenes.is_empty() || spec.spp.is_empty() || spec.spp.contains(&0) || spec.repeats == 0 || spec.kernels.is_empty() {
        return Err(err(path, "`scenes`, `spp` (each at least 1), `kernels` and `repeats` must not be empty or zero"));
    }
    if spec.spp.iter().any(|&s| s >= spec.reference_spp) {
        return Err(err(path, format!("every spp must be below reference_spp ({})", spec.reference_spp)));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    for s in &spec.scenes {
        if !dir.join(s).is_file() {
            return Err(err(path, format!("scene `{s}` is not a file (relative to the experiment file)")));
        }
    }
    Ok(spec)
}

/// Renders a Mitsuba XML scene to an EXR and prints the variant used.
const MITSUBA: &str = r#"
import sys, drjit as dr, mitsuba as mi
scene, out, spp, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
defines = dict(a.split('=', 1) for a in sys.argv[5:])
variant = 'llvm_ad_rgb' if 'llvm_ad_rgb' in mi.variants() else 'scalar_rgb'
mi.set_variant(variant)
s = mi.load_file(scene, spp=spp, **defines)
img = mi.render(s, seed=seed, spp=spp)
dr.eval(img)
dr.sync_thread()
mi.Bitmap(img).write(out)
print(f'kairos-variant={variant}')
"#;

/// Runs `cmd` to completion: its wall time and stdout, or an error with its stderr.
fn timed(mut cmd: Command, what: &str) -> Result<(f64, String), String> {
    let t = Instant::now();
    let out = cmd.output().map_err(|e| format!("{what}: cannot start: {e}"))?;
    let wall = t.elapsed().as_secs_f64();
    if !out.status.success() {
        let tail: String =
            String::from_utf8_lossy(&out.stderr).lines().rev().take(6).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("\n");
        return Err(format!("{what} failed ({}):\n{tail}", out.status));
    }
    Ok((wall, String::from_utf8_lossy(&out.stdout).into_owned()))
}

fn mitsuba(spec: &EfficiencySpec, scene: &Path, out: &Path, spp: u32, seed: u32) -> Result<(f64, String), String> {
    let mut c = Command::new(&spec.python);
    c.arg("-c").arg(MITSUBA).arg(scene).arg(out).arg(spp.to_string()).arg(seed.to_string());
    c.args(spec.defines.iter().map(|(k, v)| format!("{k}={v}")));
    timed(c, &format!("Mitsuba 3 on {} (needs `{} -m pip install mitsuba==3.9.1`)", scene.display(), spec.python))
        .map(|(t, o)| (t, o.split("kairos-variant=").nth(1).and_then(|v| v.split_whitespace().next()).unwrap_or("unknown").to_string()))
}

fn kairos(spec: &EfficiencySpec, kernel: Tracer, scene: &Path, out: &Path, spp: u32, seed: u32) -> Result<f64, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the kairos binary: {e}"))?;
    let mut c = Command::new(exe);
    c.args(["--kernel", kernel.name(), "render"]).arg(scene).args(["--spp", &spp.to_string(), "--seed", &seed.to_string(), "--out"]).arg(out);
    for (k, v) in &spec.defines {
        c.arg("-D").arg(format!("{k}={v}"));
    }
    timed(c, &format!("kairos on {}", scene.display())).map(|r| r.0)
}

fn rel_mse(reference: &crate::render::Image, path: &Path) -> Result<f64, String> {
    let img = crate::image_io::read(path)?;
    crate::image_io::compare(reference, &img).map(|c| c.rel_mse).map_err(|e| err(path, e))
}

fn stem(scene: &str) -> String {
    Path::new(scene).file_stem().map_or(scene.to_string(), |s| s.to_string_lossy().into_owned())
}

/// Runs the experiment in `path` into `out`: `results.json` and one chart per scene
/// (`chart-<scene>.svg`, `.png`). `progress` hears of each run.
pub fn run(path: &Path, out: &Path, progress: &dyn Fn(&EfficiencyRun)) -> Result<EfficiencyResults, String> {
    let spec = load(path)?;
    for &k in &spec.kernels {
        crate::kernel::select(k).map_err(|e| err(path, format!("kernel {k:?}: {e}")))?;
    }
    crate::kernel::select(Tracer::Obvhs)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let refs = out.join("ref");
    let work = out.join("images");
    for d in [&refs, &work] {
        std::fs::create_dir_all(d).map_err(|e| err(d, e))?;
    }
    let mut results = EfficiencyResults {
        schema: super::SCHEMA,
        experiment: spec.name.clone(),
        title: spec.title.clone(),
        reference_spp: spec.reference_spp,
        mitsuba_variant: String::new(),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        runs: Vec::new(),
        ratios: Vec::new(),
    };
    for scene in &spec.scenes {
        let file = dir.join(scene).canonicalize().map_err(|e| err(&dir.join(scene), e))?;
        let name = stem(scene);
        // The reference: seed 99, as the shared benchmark's; reused when there.
        let defs: String = spec.defines.iter().map(|(k, v)| format!("-{k}{v}")).collect();
        let ref_path = refs.join(format!("{name}{defs}-{}.exr", spec.reference_spp));
        if !ref_path.is_file() {
            eprintln!("{name}: rendering the {}-spp Mitsuba reference into {}", spec.reference_spp, ref_path.display());
            mitsuba(&spec, &file, &ref_path, spec.reference_spp, 99)?;
        }
        let reference = crate::image_io::read(&ref_path)?;
        // Fills Mitsuba's kernel cache, so that no timed run compiles.
        mitsuba(&spec, &file, &work.join("warm.exr"), 16, 1)?;
        for &spp in &spec.spp {
            for repeat in 0..spec.repeats {
                let seed = 5 + repeat;
                let img = work.join(format!("{name}-mitsuba-{spp}-{repeat}.exr"));
                let (wall_s, variant) = mitsuba(&spec, &file, &img, spp, seed)?;
                results.mitsuba_variant = variant;
                let mut runs = vec![(String::from("mitsuba"), wall_s, img)];
                for &k in &spec.kernels {
                    let label = format!("kairos {}", k.name());
                    let img = work.join(format!("{name}-{}-{spp}-{repeat}.exr", label.replace(' ', "-")));
                    runs.push((label, kairos(&spec, k, &file, &img, spp, seed)?, img));
                }
                for (renderer, wall_s, img) in runs {
                    let rel = rel_mse(&reference, &img)?;
                    let r =
                        EfficiencyRun { scene: name.clone(), renderer, spp, repeat, seed, wall_s, rel_mse: rel, efficiency: 1.0 / (wall_s * rel) };
                    progress(&r);
                    results.runs.push(r);
                }
            }
        }
    }
    results.ratios = ratios(&results.runs);
    write(&spec, &results, out)?;
    Ok(results)
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Each kairos kernel's mean efficiency over Mitsuba's, per scene and spp.
fn ratios(runs: &[EfficiencyRun]) -> Vec<Ratio> {
    let mut out = Vec::new();
    let mut keys: Vec<(String, u32, String)> =
        runs.iter().filter(|r| r.renderer != "mitsuba").map(|r| (r.scene.clone(), r.spp, r.renderer.clone())).collect();
    keys.sort();
    keys.dedup();
    for (scene, spp, renderer) in keys {
        let of = |who: &str| mean(runs.iter().filter(|r| r.scene == scene && r.spp == spp && r.renderer == who).map(|r| r.efficiency));
        if let (Some(k), Some(m)) = (of(&renderer), of("mitsuba")) {
            out.push(Ratio { scene, spp, renderer, over_mitsuba: k / m });
        }
    }
    out
}

/// Draws the charts again from `out/results.json` (after a change to the charts, or a run
/// whose charts failed), without rendering.
pub fn replot(path: &Path, out: &Path) -> Result<EfficiencyResults, String> {
    let spec = load(path)?;
    let file = out.join("results.json");
    let text = std::fs::read_to_string(&file).map_err(|e| err(&file, format!("cannot read: {e}; run the experiment first")))?;
    let results: EfficiencyResults = serde_json::from_str(&text).map_err(|e| err(&file, e))?;
    charts(&spec, &results, out)?;
    Ok(results)
}

fn write(spec: &EfficiencySpec, results: &EfficiencyResults, out: &Path) -> Result<(), String> {
    let json = serde_json::to_string_pretty(results).expect("results serialise");
    crate::outputs::write_or_rescue(&out.join("results.json"), &|p| std::fs::write(p, &json).map_err(|e| err(p, e)))?;
    charts(spec, results, out)
}

fn charts(spec: &EfficiencySpec, results: &EfficiencyResults, out: &Path) -> Result<(), String> {
    for scene in spec.scenes.iter().map(|s| stem(s)) {
        let mut names: Vec<String> = results.runs.iter().filter(|r| r.scene == scene).map(|r| r.renderer.clone()).collect();
        names.sort();
        names.dedup();
        let series = names
            .iter()
            .map(|who| {
                let points = spec
                    .spp
                    .iter()
                    .filter_map(|&spp| {
                        let at = || results.runs.iter().filter(|r| r.scene == scene && &r.renderer == who && r.spp == spp);
                        Some((mean(at().map(|r| r.wall_s))?, mean(at().map(|r| r.rel_mse))?))
                    })
                    .collect();
                let label = if who == "mitsuba" { format!("Mitsuba 3 {}", results.mitsuba_variant) } else { who.clone() };
                chart::Series { name: label, points }
            })
            .collect();
        let c = chart::Chart {
            title: format!("{} [{scene}, spp {:?}, {} cores]", spec.title, spec.spp, results.cores),
            x_label: "wall time (s)".into(),
            y_label: "relMSE".into(),
            log_x: true,
            log_y: true,
            x_ticks: None,
            series,
        };
        let svg = c.svg()?;
        let base: PathBuf = out.join(format!("chart-{scene}"));
        std::fs::write(base.with_extension("svg"), &svg).map_err(|e| err(&base.with_extension("svg"), e))?;
        std::fs::write(base.with_extension("png"), chart::png(&svg)?).map_err(|e| err(&base.with_extension("png"), e))?;
    }
    Ok(())
}
