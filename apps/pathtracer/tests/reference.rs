//! Agreement with Mitsuba 3 (`../shared/REFERENCE.md`): a scene rendered by both at
//! independent seeds agrees in expectation block by block, with a depth limit and without
//! one (Russian roulette only), and the same test rejects kairos's images scaled by 1.01.
//! Scenes: `scenes/cornell-box.xml` (an area light), `scenes/bunny-sky.xml` (a constant sky
//! and an area light at once) and `scenes/dragon-sky.xml` (the full Stanford dragon under a
//! constant sky; `scripts/fetch-meshes.sh` fetches it).
//!
//! These tests need Mitsuba 3 (`pip install mitsuba==3.9.1`, with Debian's `libllvm19` for
//! its `llvm_ad_rgb` variant), so they are `#[ignore]`d: `cargo test` lists them as ignored,
//! and `.ci/run` installs what they need and runs them with `--ignored`. Run without
//! Mitsuba, they fail; they never pass by skipping.

use kairos_pathtracer::agreement::agree;
use kairos_pathtracer::image_io::read_pfm;
use kairos_pathtracer::render::{Image, RenderSettings, render};
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions};
use std::path::{Path, PathBuf};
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

/// Mitsuba's renders of `scene` at seeds 1..=SEEDS.
fn mitsuba(scene: &Path, max_depth: i32) -> Vec<Image> {
    let stem = scene.file_stem().unwrap().to_string_lossy();
    let dir = std::env::temp_dir().join(format!("kairos-reference-{}-{stem}-{max_depth}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let prefix = dir.join("mitsuba-");
    let mut cmd = Command::new("python3");
    cmd.arg(root().join("scripts/mitsuba-render.py")).arg(scene).arg("--out-prefix").arg(&prefix).arg("--seeds");
    cmd.args((1..=SEEDS).map(|s| s.to_string()));
    for (k, v) in defines(max_depth) {
        cmd.arg("-D").arg(format!("{k}={v}"));
    }
    let out = cmd.output().unwrap_or_else(|e| panic!("this test needs python3 with Mitsuba 3 (`pip install mitsuba==3.9.1`): {e}"));
    assert!(
        out.status.success(),
        "scripts/mitsuba-render.py failed; this test needs Mitsuba 3 (`pip install mitsuba==3.9.1`; .ci/run installs it):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("Mitsuba 3 variant: {}", String::from_utf8_lossy(&out.stdout).trim());
    let images = (1..=SEEDS).map(|s| read_pfm(&PathBuf::from(format!("{}{s}.pfm", prefix.display())))).collect::<Result<Vec<_>, _>>().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    images
}

fn kairos(scene: &Path, max_depth: i32) -> Vec<Image> {
    let registry = kairos_pathtracer::registry();
    let spec = ClusterSpec::load(&root().join("specs/clusters/workstation.toml"), &registry).unwrap();
    let loaded = kairos_pathtracer::scene::load(scene, &defines(max_depth)).unwrap();
    assert_eq!((loaded.camera.width, loaded.camera.height), (RES, RES));
    (0..SEEDS)
        .map(|s| {
            let d = loaded.defaults.clone();
            let settings = RenderSettings {
                spp: d.spp.unwrap(),
                max_depth: d.max_depth.unwrap(),
                rr_depth: d.rr_depth.unwrap(),
                blocks: 4,
                seed: 1000 + s,
                ..RenderSettings::default()
            };
            let opts = RunOptions { clock: ClockKind::Real, ..RunOptions::default() };
            let mut r = render(loaded.clone(), settings, &spec, &registry, &opts).unwrap();
            assert_eq!(r.report.app["samples_accumulated"], r.report.app["samples_requested"]);
            r.images.swap_remove(0)
        })
        .collect()
}

fn scaled(images: &[Image], k: f32) -> Vec<Image> {
    images.iter().map(|i| Image { rgb: i.rgb.iter().map(|p| p.map(|c| c * k)).collect(), ..i.clone() }).collect()
}

/// Both renderers agree on `scene` at each depth, and a 1% brighter kairos does not.
fn agrees(scene: &Path, depths: &[i32]) {
    for &max_depth in depths {
        let reference = mitsuba(scene, max_depth);
        let ours = kairos(scene, max_depth);
        let a = agree(&reference, &ours, 8, 0.01).unwrap();
        eprintln!("{} max_depth {max_depth}: {a:?}", scene.display());
        assert!(a.agree, "kairos and Mitsuba 3 disagree on {} at max_depth {max_depth}: {a:?}", scene.display());
        let off = agree(&reference, &scaled(&ours, 1.01), 8, 0.01).unwrap();
        eprintln!("{} max_depth {max_depth}, kairos × 1.01: {off:?}", scene.display());
        assert!(!off.agree, "a 1% brighter image passed on {} at max_depth {max_depth}: {off:?}", scene.display());
    }
}

#[test]
#[ignore = "needs Mitsuba 3 (pip install mitsuba==3.9.1); .ci/run runs it"]
fn kairos_agrees_with_mitsuba_3_and_rejects_a_one_percent_bias() {
    agrees(&root().join("scenes/cornell-box.xml"), &[5, -1]);
}

#[test]
#[ignore = "needs Mitsuba 3 (pip install mitsuba==3.9.1); .ci/run runs it"]
fn kairos_agrees_with_mitsuba_3_under_a_constant_sky_and_an_area_light() {
    agrees(&root().join("scenes/bunny-sky.xml"), &[5, -1]);
}

#[test]
#[ignore = "needs Mitsuba 3 and the dragon (scripts/fetch-meshes.sh); .ci/run runs it"]
fn the_dragon_under_a_constant_sky_agrees_with_mitsuba_3() {
    let mesh = root().join("data/meshes/dragon_vrip.ply");
    assert!(mesh.is_file(), "{} is missing: run scripts/fetch-meshes.sh", mesh.display());
    agrees(&root().join("scenes/dragon-sky.xml"), &[5]);
}
