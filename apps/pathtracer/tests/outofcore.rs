//! Out of core for real: a block store several times larger than the memory budget renders
//! on the real clock through the disk backend, and the image is the in-core one.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What the process may hold beyond `--mem-budget` (README: Out of core).
const FIXED_OVERHEAD: u64 = 48 << 20;

fn kairos(args: &[&str]) -> String {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = Command::new(env!("CARGO_BIN_EXE_kairos")).args(args).current_dir(root).output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "kairos {}: {stderr}", args.join(" "));
    format!("{stdout}{stderr}")
}

/// A rippled sheet of `n`×`n` vertices over the box's floor, as binary PLY.
fn write_sheet(path: &Path, n: u32) {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        n * n,
        2 * (n - 1) * (n - 1)
    )
    .into_bytes();
    for j in 0..n {
        for i in 0..n {
            let (u, v) = (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
            let y = 0.3 + 0.08 * (u * 40.0).sin() * (v * 33.0).cos();
            for c in [u * 1.6 - 0.8, y, v * 1.6 - 0.8] {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let k = (j * n + i) as i32;
            for f in [[k, k + n as i32, k + 1], [k + 1, k + n as i32, k + n as i32 + 1]] {
                b.push(3);
                for x in f {
                    b.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
    }
    std::fs::write(path, b).unwrap();
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_scene_four_times_the_budget_renders_the_in_core_image_within_the_budget() {
    let dir = std::env::temp_dir().join(format!("kairos-outofcore-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    write_sheet(&dir.join("sheet.ply"), 800);
    let box_scene = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes/dragon-room.toml")).unwrap();
    let scene = box_scene.replace("../data/meshes/dragon_vrip.ply.gz", "sheet.ply").replace("scale = 7, rotate", "scale = 1, rotate");
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    let store = dir.join("store");
    let p = |p: &Path| p.to_str().unwrap().to_owned();
    kairos(&["scene", "build", &p(&dir.join("scene.toml")), "--blocks", "16", "--out", &p(&store)]);

    let manifest = json(&store.join("manifest.json"));
    let sizes: Vec<u64> = manifest["blocks"].as_array().unwrap().iter().map(|b| b["bytes"].as_u64().unwrap()).collect();
    let (largest, scene_bytes) = (*sizes.iter().max().unwrap(), sizes.iter().sum::<u64>());
    // Two blocks, and room for one tile's rays (48×48 pixels × 2 spp × 96 bytes, four times:
    // the queue, its working copy, hits and forwarded rays) and the film.
    let budget = 2 * largest + 4 * 48 * 48 * 2 * 96 + 48 * 48 * 24;
    assert!(
        scene_bytes > 4 * budget && scene_bytes > budget + FIXED_OVERHEAD,
        "the scene ({scene_bytes} B) must dwarf the budget ({budget} B) and the overhead"
    );

    let common = ["--res", "48x48", "--spp", "2", "--max-depth", "4"];
    let (in_img, oc_img) = (dir.join("in.exr"), dir.join("oc.exr"));
    let (in_rep, oc_rep) = (dir.join("in.json"), dir.join("oc.json"));
    let mut a = vec!["render".to_string(), p(&store), "--cluster".into(), "specs/clusters/workstation.toml".into()];
    a.extend(common.iter().map(|s| s.to_string()));
    a.extend(["--out".into(), p(&in_img), "--report".into(), p(&in_rep)]);
    kairos(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let mut b = vec!["render".to_string(), p(&store), "--mem-budget".into(), budget.to_string()];
    b.extend(common.iter().map(|s| s.to_string()));
    b.extend(["--out".into(), p(&oc_img), "--report".into(), p(&oc_rep)]);
    let said = kairos(&b.iter().map(String::as_str).collect::<Vec<_>>());

    let cmp: Value = serde_json::from_str(&kairos(&["compare", &p(&in_img), &p(&oc_img), "--json"])).unwrap();
    assert_eq!((cmp["rel_mse"].as_f64(), cmp["mae"].as_f64()), (Some(0.0), Some(0.0)), "out of core changed the image: {cmp}");

    let r = json(&oc_rep);
    let ram = r["memories"].as_array().unwrap().iter().find(|m| m["kind"] == "host").unwrap();
    let peak = ram["peak_bytes"].as_u64().unwrap();
    assert!(peak <= budget, "the runtime held {peak} B in a {budget} B budget");
    let disk = r["channels"].as_array().unwrap().iter().find(|c| c["kind"] == "disk").unwrap();
    let read = disk["io_bytes"].as_u64().unwrap();
    let files: u64 = manifest["blocks"].as_array().unwrap().iter().map(|b| b["file_bytes"].as_u64().unwrap()).sum();
    assert!(read > files, "the disk channel read {read} B of a {files} B store: every block once at most, not out of core");
    assert!(ram["hit_rate"].as_f64().unwrap() < 1.0 && ram["block_reads"].as_u64().unwrap() > 0);
    let rss = r["peak_rss_bytes"].as_u64().unwrap();
    assert!(rss > 0, "peak resident memory not measured");
    assert!(rss <= budget + FIXED_OVERHEAD, "peak resident memory {rss} B over the budget {budget} B plus {FIXED_OVERHEAD} B");
    // The in-core run held the whole scene: the same measure sees it.
    let rss_in = json(&in_rep)["peak_rss_bytes"].as_u64().unwrap();
    assert!(rss_in as f64 > 0.5 * scene_bytes as f64, "in core, peak resident memory {rss_in} B for a {scene_bytes} B scene");
    assert!(said.contains("block reads hit") && said.contains("channel local.disk->local.ram: read"), "{said}");
    eprintln!("scene {scene_bytes} B, budget {budget} B: read {read} B, peak {peak} B, rss {rss} B (in core {rss_in} B)");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_budget_below_one_jobs_inputs_is_refused_before_any_work() {
    let dir = std::env::temp_dir().join(format!("kairos-outofcore-small-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_kairos")).args(args).current_dir(&root).output().unwrap();
    let store = dir.join("store");
    assert!(run(&["scene", "build", "scenes/cornell-box.toml", "--blocks", "2", "--out", store.to_str().unwrap()]).status.success());
    let out = dir.join("never.png");
    let o = run(&["render", store.to_str().unwrap(), "--mem-budget", "64KiB", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("cannot hold one job's inputs") && err.contains("--mem-budget"), "{err}");
    assert!(!out.exists(), "a refused render wrote an image");
    let _ = std::fs::remove_dir_all(&dir);
}
