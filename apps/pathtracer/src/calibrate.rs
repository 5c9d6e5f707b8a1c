//! `kairos calibrate`: the path tracer's jobs run at several sizes on the cluster's real
//! devices (tiles of several sizes make ray batches of several sizes; stores cut into
//! several block counts make blocks of several sizes), its channels are probed with blocks
//! of several sizes, and the timing model is fitted to all of it by least squares.

use crate::render::{Blocks, RenderSettings, Request, SceneView, render_requests};
use kairos_runtime::calibrate::{Fitted, Samples, fit_all, probe_channels};
use kairos_runtime::{Bytes, ClockKind, ClusterSpec, Dcg, Registry, RunOptions};
use std::path::Path;
use std::sync::Arc;

/// Pixels per generate job, one run each.
const TILES: [u32; 3] = [256, 1024, 4096];
/// Block counts of the calibration stores.
const BLOCKS: [usize; 3] = [1, 4, 16];
const PROBE: [u64; 4] = [64 << 10, 1 << 20, 8 << 20, 32 << 20];

/// Calibrates the cluster of `spec_path` with `scene` (the embedded default when `None`).
/// Returns the fit and the spec text that carries it.
pub fn run(spec_path: &Path, scene: Option<&Path>, registry: &Registry, progress: &dyn Fn(&str)) -> Result<(Fitted, String), String> {
    let text = std::fs::read_to_string(spec_path).map_err(|e| format!("{}: cannot read: {e}", spec_path.display()))?;
    let spec = ClusterSpec::parse(&text, spec_path, registry).map_err(|e| e.to_string())?;
    let dcg = Dcg::from_spec(&spec);
    let scene = match scene {
        Some(p) => crate::scene::load(p, &[]).map_err(|e| e.to_string())?,
        None => crate::scene::default_scene(96, 96).map_err(|e| format!("camera: {e}"))?,
    };
    let camera = scene.camera.resized(96, 96).map_err(|e| format!("camera: {e}"))?;
    let scratch = std::env::temp_dir().join(format!("kairos-calibrate-{}", std::process::id()));
    let mut samples = Samples::default();
    let result = (|| {
        for &n in &BLOCKS {
            let dir = scratch.join(format!("store-{n}"));
            let m = crate::store::build(&scene, Path::new("calibration"), n, &dir, &|_, _| {}).map_err(|e| e.to_string())?;
            for &tile in &TILES {
                progress(&format!("{n} blocks, tiles of {tile} pixels"));
                let view = SceneView { materials: scene.materials.clone(), lights: scene.lights.clone(), camera: camera.clone() };
                let settings = RenderSettings { spp: 2, max_depth: 4, blocks: n, tile, ..RenderSettings::default() };
                let req = Request { camera: camera.clone(), spp: 2, seed: 0 };
                let blocks = Blocks::Store { dir: dir.clone(), manifest: Arc::new(m.clone()) };
                let opts = RunOptions { clock: ClockKind::Real, validate: false, ..RunOptions::default() };
                let r = render_requests(view, blocks, vec![req], settings, &spec, registry, &opts).map_err(|e| e.to_string())?;
                samples.add_run(&dcg, &r.kinds, &r.schedule);
            }
        }
        progress("channels");
        let sizes: Vec<Bytes> = PROBE.iter().map(|&b| Bytes(b)).collect();
        probe_channels(&dcg, registry, &spec.backend_options, &sizes, 3, &scratch, &mut samples)
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    result?;
    let fitted = fit_all(&samples);
    let header = format!(
        "# Calibrated by `kairos calibrate --cluster {}` on this machine: exec constants fitted by\n# least squares to {} measured E-jobs, channel constants to {} probe transfers.\n",
        spec_path.display(),
        samples.exec.values().map(Vec::len).sum::<usize>(),
        samples.channels.values().map(Vec::len).sum::<usize>()
    );
    let out = fitted.apply_to_spec(&text, &dcg, &header)?;
    // What is written must read back as a spec this build accepts.
    ClusterSpec::parse(&out, spec_path, registry).map_err(|e| format!("the calibrated spec does not check (a bug): {e}"))?;
    Ok((fitted, out))
}
