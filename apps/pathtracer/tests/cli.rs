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
