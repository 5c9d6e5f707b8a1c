//! Agreement with Mitsuba 3 (`../shared/REFERENCE.md`): `scenes/cornell-box.xml` rendered by
//! both at independent seeds agrees in expectation block by block, with a depth limit and
//! without one (Russian roulette only); the same test rejects kairos's images scaled by 1.01.
//! Mitsuba is installed by `.ci/run` (`pip install mitsuba`); under `CI=true` a missing
//! Mitsuba fails this test.

use kairos_pathtracer::agreement::agree;
use kairos_pathtracer::image_io::read_pfm;
use kairos_pathtracer::render::{Image, RenderSettings, render};
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use std::path::PathBuf;
use std::process::Command;

const SEEDS: u64 = 8;
const RES: u32 = 64;
const SPP: u32 = 64;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn defines(max_depth: i32) -> Vec<(String, String)> {
    [("spp", SPP.to_string()), ("width", RES.to_string()), ("height", RES.to_string()), ("max_depth", max_depth.to_string())]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// Mitsuba's renders at seeds 1..=SEEDS, or why it could not run.
fn mitsuba(max_depth: i32) -> Result<Vec<Image>, String> {
    let dir = std::env::temp_dir().join(format!("kairos-reference-{}-{max_depth}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let prefix = dir.join("mitsuba-");
    let mut cmd = Command::new("python3");
    cmd.arg(root().join("scripts/mitsuba-render.py")).arg(root().join("scenes/cornell-box.xml")).arg("--out-prefix").arg(&prefix).arg("--seeds");
    cmd.args((1..=SEEDS).map(|s| s.to_string()));
    for (k, v) in defines(max_depth) {
        cmd.arg("-D").arg(format!("{k}={v}"));
    }
    let out = cmd.output().map_err(|e| format!("cannot run python3: {e}"))?;
    if !out.status.success() {
        return Err(format!("scripts/mitsuba-render.py failed:\n{}", String::from_utf8_lossy(&out.stderr)));
    }
    eprintln!("Mitsuba 3 variant: {}", String::from_utf8_lossy(&out.stdout).trim());
    let images = (1..=SEEDS).map(|s| read_pfm(&PathBuf::from(format!("{}{s}.pfm", prefix.display())))).collect::<Result<Vec<_>, _>>();
    let _ = std::fs::remove_dir_all(&dir);
    images
}

fn kairos(max_depth: i32) -> Vec<Image> {
    let registry = kairos_pathtracer::registry();
    let spec = ClusterSpec::load(&root().join("specs/clusters/workstation.toml"), &registry).unwrap();
    (0..SEEDS)
        .map(|s| {
            let scene = kairos_pathtracer::scene::load(&root().join("scenes/cornell-box.xml"), &defines(max_depth)).unwrap();
            assert_eq!((scene.camera.width, scene.camera.height), (RES, RES));
            let d = scene.defaults.clone();
            let settings = RenderSettings {
                spp: d.spp.unwrap(),
                max_depth: d.max_depth.unwrap(),
                rr_depth: d.rr_depth.unwrap(),
                blocks: 4,
                seed: 1000 + s,
                ..RenderSettings::default()
            };
            let opts = RunOptions { clock: ClockKind::Real, ..RunOptions::default() };
            let mut r = render(scene, settings, &spec, &registry, &opts).unwrap();
            assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
            r.images.swap_remove(0)
        })
        .collect()
}

fn scaled(images: &[Image], k: f32) -> Vec<Image> {
    images.iter().map(|i| Image { rgb: i.rgb.iter().map(|p| p.map(|c| c * k)).collect(), ..i.clone() }).collect()
}

#[test]
fn kairos_agrees_with_mitsuba_3_and_rejects_a_one_percent_bias() {
    for max_depth in [5, -1] {
        let reference = match mitsuba(max_depth) {
            Ok(r) => r,
            Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => panic!("Mitsuba 3 is required under CI=true: {e}"),
            Err(e) => {
                eprintln!("NOT RUN: the reference test needs Mitsuba 3 (`pip install mitsuba`): {e}");
                return;
            }
        };
        let ours = kairos(max_depth);
        let a = agree(&reference, &ours, 8, 0.01).unwrap();
        eprintln!("max_depth {max_depth}: {a:?}");
        assert!(a.agree, "kairos and Mitsuba 3 disagree at max_depth {max_depth}: {a:?}");
        let off = agree(&reference, &scaled(&ours, 1.01), 8, 0.01).unwrap();
        eprintln!("max_depth {max_depth}, kairos × 1.01: {off:?}");
        assert!(!off.agree, "a 1% brighter image passed at max_depth {max_depth}: {off:?}");
    }
}
