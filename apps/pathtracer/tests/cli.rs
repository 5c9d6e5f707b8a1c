//! The `kairos` command line, as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn kairos(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_kairos")).args(args).current_dir(root()).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn spec_check_describes_the_papers_cluster() {
    let (code, out, err) = kairos(&["spec", "check", "specs/clusters/hpg17-fig7.toml"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("8 nodes, 84 compute devices, 24 memory devices"), "{out}");
    assert!(out.contains("32 × cpu / i7-4770-thread") && out.contains("6 × wgpu / gtx-titan"), "{out}");
    assert!(out.contains("56 × tcp, 11.50 MB/s to 115.00 MB/s"), "{out}");
}

#[test]
fn spec_check_names_the_broken_line() {
    let text = std::fs::read_to_string(root().join("specs/clusters/hpg17-fig7.toml")).unwrap();
    let broken = text.replacen(r#"memory = "ram" },"#, r#"memory = "ramm" },"#, 1);
    let line = broken[..broken.find("\"ramm\"").unwrap()].matches('\n').count() + 1;
    let dir = std::env::temp_dir().join(format!("kairos-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.toml");
    std::fs::write(&path, broken).unwrap();
    let (code, _, err) = kairos(&["spec", "check", path.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains(&format!("broken.toml:{line}:")), "expected line {line}: {err}");
    assert!(err.contains("`ramm`") && err.contains("help:"), "{err}");
}

#[test]
fn scheduler_help_lists_the_policies() {
    let (code, out, _) = kairos(&["render", "--scheduler", "help"]);
    assert_eq!(code, 0);
    for s in ["gmb", "round-robin", "random"] {
        assert!(out.contains(s), "{out}");
    }
}

#[test]
fn backends_are_listed_with_what_this_build_lacks() {
    let (code, out, _) = kairos(&["spec", "backends"]);
    assert_eq!(code, 0);
    assert!(out.contains("cpu") && out.contains("memcpy") && out.contains("empty"), "{out}");
    assert!(out.contains("wgpu") && out.contains("not in this build"), "{out}");
}

#[test]
fn render_writes_the_image_it_names_and_a_report() {
    let dir = std::env::temp_dir().join(format!("kairos-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (out, report) = (dir.join("img.png"), dir.join("report.json"));
    let (code, stdout, err) =
        kairos(&["render", "--res", "16x12", "--spp", "2", "--blocks", "4", "--out", out.to_str().unwrap(), "--report", report.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stdout.trim(), out.to_str().unwrap());
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["samples_requested"], 16 * 12 * 2);
    assert_eq!(r["samples_accumulated"], 16 * 12 * 2);
    assert!(r["rays_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(r["clock"], "real");
    let pfm = dir.join("img.pfm");
    let (code, _, err) = kairos(&["render", "--res", "8x8", "--spp", "1", "--out", pfm.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read(&pfm).unwrap().len(), "PF\n8 8\n-1\n".len() + 8 * 8 * 12);
}

#[test]
fn render_refuses_bad_arguments_clearly() {
    let (code, _, err) = kairos(&["render", "--res", "16by16"]);
    assert_ne!(code, 0);
    assert!(err.contains("WIDTHxHEIGHT"), "{err}");
    let (code, _, err) = kairos(&["render", "--res", "8x8", "--out", "x.bmp"]);
    assert_eq!(code, 1);
    assert!(err.contains("unknown image format"), "{err}");
    let (code, _, err) = kairos(&["render", "--clock", "sundial"]);
    assert_eq!(code, 1);
    assert!(err.contains("unknown clock"), "{err}");
    for (args, want) in [
        (&["--spp", "0"][..], "'0' for '--spp"),
        (&["--clients", "0"][..], "'0' for '--clients"),
        (&["--blocks", "0"][..], "not a block count"),
        (&["--max-depth", "-2"][..], "'-2' for '--max-depth"),
        (&["--ray-weight", "0"][..], "'0' for '--ray-weight"),
    ] {
        let (code, _, err) = kairos(&[&["render"][..], args].concat());
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want) && !err.contains("internal error"), "{args:?}: {err}");
    }
}

/// Outputs are checked before the render starts: a frame that would take minutes is never
/// rendered only to fail on its write.
#[test]
fn render_refuses_an_output_it_cannot_write_before_any_work() {
    for flag in ["--out", "--report", "--trace"] {
        let path = if flag == "--out" { "/nonexistent/dir/x.png" } else { "/nonexistent/dir/x.json" };
        let (code, _, err) = kairos(&["render", "--res", "4096x4096", "--spp", "256", flag, path]);
        assert_eq!(code, 1, "{flag}: {err}");
        assert!(err.contains(&format!("{flag} {path}")) && err.contains("does not exist"), "{flag}: {err}");
        assert!(!err.contains("rendered"), "{flag}: it rendered first: {err}");
    }
    let (code, _, err) = kairos(&["experiment", "specs/experiments/fig8.toml", "--out", "/proc/kairos-results"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--out /proc/kairos-results") && !err.contains("runs in"), "{err}");
}

#[test]
fn compare_reports_how_far_two_renders_are() {
    let dir = std::env::temp_dir().join(format!("kairos-compare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.pfm"), dir.join("b.pfm"));
    for (p, seed) in [(&a, "1"), (&b, "2")] {
        let (code, _, err) = kairos(&["render", "--res", "8x8", "--spp", "4", "--seed", seed, "--out", p.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, out, _) = kairos(&["compare", a.to_str().unwrap(), a.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0);
    let same: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(same["rel_mse"], 0.0);
    let (code, out, _) = kairos(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0);
    let diff: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(diff["rel_mse"].as_f64().unwrap() > 0.0);
    let (code, _, err) = kairos(&["compare", a.to_str().unwrap(), "missing.pfm"]);
    assert_eq!(code, 1);
    assert!(err.contains("missing.pfm"), "{err}");
}

#[test]
fn bench_trace_reports_rates_apart_from_the_build() {
    let (code, out, err) = kairos(&["bench", "trace", "apps/pathtracer/assets/bunny.ply", "--rays", "20000", "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["triangles"], 3674);
    assert_eq!(r["rays"], 20000);
    assert!(r["closest_rays_per_s"].as_f64().unwrap() > 0.0 && r["any_rays_per_s"].as_f64().unwrap() > 0.0);
    let hit = r["hit_fraction"].as_f64().unwrap();
    assert!(hit > 0.1 && hit < 0.9, "{hit}");
    let (code, _, err) = kairos(&["bench", "trace", "nothing.obj"]);
    assert_eq!(code, 1);
    assert!(err.contains("nothing.obj"), "{err}");
}

#[test]
fn calibrate_fits_every_kind_and_the_disk_and_writes_a_spec_that_renders() {
    let dir = std::env::temp_dir().join(format!("kairos-calibrate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("calibrated.toml");
    let (code, stdout, err) = kairos(&["calibrate", "--cluster", "specs/clusters/workstation-disk.toml", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    for kind in ["generate", "intersect", "shade", "shadow", "accumulate"] {
        assert!(stdout.lines().any(|l| l.starts_with("exec") && l.contains(kind) && l.contains("median error")), "no fit for {kind}:\n{stdout}");
    }
    assert!(stdout.lines().any(|l| l.starts_with("channel local.disk->local.ram") && l.contains("bandwidth")), "{stdout}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("# Calibrated by") && text.contains("[[timing.exec]]") && text.contains("kind = \"intersect\""), "{text}");
    let (code, _, err) = kairos(&["spec", "check", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let (img, store) = (dir.join("c.png"), dir.join("store"));
    let (code, _, err) = kairos(&["scene", "build", "scenes/cornell-box.toml", "--blocks", "2", "--out", store.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let args =
        ["render", store.to_str().unwrap(), "--cluster", out.to_str().unwrap(), "--res", "16x16", "--spp", "1", "--out", img.to_str().unwrap()];
    let (code, _, err) = kairos(&args);
    assert_eq!(code, 0, "a calibrated spec renders: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--trace` writes the run's timelines (built only when asked: it holds an event per job).
#[test]
fn render_writes_the_trace_it_is_asked_for() {
    let dir = std::env::temp_dir().join(format!("kairos-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("t.json");
    let (code, _, err) =
        kairos(&["render", "--res", "8x8", "--spp", "2", "--out", dir.join("i.pfm").to_str().unwrap(), "--trace", trace.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    let events = v["traceEvents"].as_array().expect("a Chrome trace");
    assert!(events.iter().any(|e| e["ph"] == "X"), "the trace has no timed event: {} events", events.len());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Embree kernel renders the pure-Rust kernel's image: random numbers are drawn per
/// pixel, sample and depth, so paths take the same turns, and hit points differ by float
/// error (t to 1e-4 relative) except where a ray grazes an edge the kernels split differently.
#[cfg(feature = "embree")]
#[test]
fn the_embree_kernel_renders_the_pure_rust_kernels_image() {
    let dir = std::env::temp_dir().join(format!("kairos-embree-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut images = Vec::new();
    for k in ["obvhs", "embree"] {
        let (out, report) = (dir.join(format!("{k}.pfm")), dir.join(format!("{k}.json")));
        let args = ["render", "--kernel", k, "--res", "64x64", "--spp", "8", "--out", out.to_str().unwrap(), "--report", report.to_str().unwrap()];
        let (code, _, err) = kairos(&args);
        assert_eq!(code, 0, "{err}");
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert_eq!(r["kernel"], k, "the report names the kernel that traced");
        images.push(kairos_pathtracer::image_io::read(&out).unwrap());
    }
    let close = |a: &[f32; 3], b: &[f32; 3]| (0..3).all(|k| (a[k] - b[k]).abs() <= 1e-3 * a[k].abs().max(1e-2));
    let same = images[0].rgb.iter().zip(&images[1].rgb).filter(|(a, b)| close(a, b)).count();
    let n = images[0].rgb.len();
    let c = kairos_pathtracer::image_io::compare(&images[0], &images[1]).unwrap();
    assert!(same as f64 >= 0.99 * n as f64, "{same} of {n} pixels agree to 0.1%; relMSE {:e}", c.rel_mse);
    assert!(c.rel_mse < 1e-4, "relMSE {:e} between the kernels' images", c.rel_mse);
}
