//! A broken spec gets an error that names the file, the line and a fix.

use kairos_runtime::ClusterSpec;
use kairos_tests::cluster;

fn fig7() -> String {
    std::fs::read_to_string(cluster("hpg17-fig7.toml")).unwrap()
}

/// Line (1-based) of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap_or_else(|| panic!("`{needle}` not in text"))].matches('\n').count() + 1
}

fn check(text: &str, expect_line: usize, expect_words: &[&str]) {
    let err = ClusterSpec::parse(text, "broken.toml".as_ref(), &kairos_pathtracer::registry()).expect_err("the spec should be refused");
    let msg = err.to_string();
    assert_eq!(err.line, expect_line, "wrong line in: {msg}");
    assert!(msg.starts_with(&format!("broken.toml:{expect_line}:")), "{msg}");
    for w in expect_words {
        assert!(msg.contains(w), "`{w}` missing from: {msg}");
    }
    assert!(msg.contains("help: "), "no fix offered: {msg}");
}

#[test]
fn the_shipped_specs_are_valid() {
    let reg = kairos_pathtracer::registry();
    for f in [
        "hpg17-fig7.toml",
        "hpg17-fig9.toml",
        "workstation.toml",
        "workstation-disk.toml",
        "workstation-wgpu.toml",
        "workstation-opencl.toml",
        "workstation-hetero.toml",
        "single-core.toml",
        "two-memories.toml",
    ] {
        let s = ClusterSpec::load(&cluster(f), &reg).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(!s.computes.is_empty());
    }
    let s = ClusterSpec::load(&cluster("hpg17-fig7.toml"), &reg).unwrap();
    assert_eq!((s.nodes.len(), s.computes.len(), s.memories.len()), (8, 84, 24));
    // A–A pairs at 1 GbE, every pair with B, C, D or R at 100 Mb.
    let a = s.channels.iter().find(|c| c.name == "A1.ram->A2.ram").unwrap();
    let b = s.channels.iter().find(|c| c.name == "A1.ram->B.ram").unwrap();
    assert!((a.bandwidth.0 - 115e6).abs() < 1.0 && (b.bandwidth.0 - 11.5e6).abs() < 1.0);
}

#[test]
fn unknown_backend() {
    let t = fig7().replacen(r#"backend = "wgpu", class = "gtx-titan-x""#, r#"backend = "cuda", class = "gtx-titan-x""#, 1);
    check(&t, line_of(&t, r#""cuda""#), &["unknown compute backend `cuda`", "cpu", "wgpu"]);
}

#[test]
fn channel_to_nowhere() {
    let t = fig7().replacen(r#"{ from = "ram",  to = "gpu", kind = "pcie""#, r#"{ from = "ram",  to = "vram", kind = "pcie""#, 1);
    check(&t, line_of(&t, r#""vram""#), &["channel end `vram` is not a memory of node", "disk, gpu, ram"]);
}

#[test]
fn compute_device_without_memory() {
    let t = fig7().replacen(r#"class = "i7-4770-thread", count = 8, memory = "ram""#, r#"class = "i7-4770-thread", count = 8, memory = "dram""#, 1);
    check(&t, line_of(&t, r#""dram""#), &["attached to memory `dram`", "attach it to one of"]);
}

#[test]
fn data_that_can_never_reach_a_device() {
    // Node R's RAM gets no channel from its disk and no LAN: R's devices can never see the scene.
    let mut t = fig7();
    let r_type = t.find("[node_types.R]").unwrap();
    let rest =
        t[r_type..].replacen(r#"    { from = "disk", to = "ram", kind = "disk", latency = "8 ms",  bandwidth = "130 MB/s", duplex = true },"#, "", 1);
    t.replace_range(r_type.., &rest);
    t = t.replace("[[network]]\nname = \"lan\"", "[[network]]\nname = \"lan\"\nnodes = [\"A1\", \"A2\", \"A3\", \"A4\", \"B\", \"C\", \"D\"]");
    let line = line_of(&t[r_type..], r#"{ name = "ram",  kind = "host""#) + t[..r_type].matches('\n').count();
    check(&t, line, &["data `scene`", "can never reach memory `R.ram`", "add a channel into `R.ram`"]);
}

#[test]
fn duplicate_names() {
    let t = fig7().replacen("name = \"A2\"", "name = \"A1\"", 1);
    check(&t, line_of(&t, "name = \"A1\"\ntype = \"A\"\nholds = { disk = [\"scene\"] }\n[[node]]\nname = \"A1\"") + 4, &["duplicate node name `A1`"]);
}

#[test]
fn malformed_toml_and_bad_units() {
    let t = fig7().replacen(r#"nic = "115 MB/s""#, r#"nic = "115 MB/sec""#, 1);
    check(&t, line_of(&t, r#""115 MB/sec""#), &["unknown unit `MB/sec`"]);
    let t = fig7().replacen("[[network]]", "[[network]\n", 1);
    let err = ClusterSpec::parse(&t, "broken.toml".as_ref(), &kairos_pathtracer::registry()).unwrap_err();
    assert_eq!(err.line, line_of(&t, "[[network]\n"), "{err}");
    let t = fig7().replacen("nic = \"115 MB/s\"", "nic = \"115 MB/s\"\nspeed = 3", 1);
    check(&t, line_of(&t, "speed = 3"), &["unknown field `speed`"]);
}

#[test]
fn a_missing_file_says_so() {
    let e = ClusterSpec::load("no/such/spec.toml".as_ref(), &kairos_pathtracer::registry()).unwrap_err().to_string();
    assert!(e.contains("no/such/spec.toml") && e.contains("cannot read"), "{e}");
}

/// Backend options are checked as the spec loads: an unknown backend, an option its backend
/// does not take, or a value it cannot use, each at its line.
#[test]
fn bad_backend_options_are_refused_at_their_line() {
    let base = std::fs::read_to_string(cluster("workstation.toml")).unwrap();
    let text = format!("{base}\n[backend.wgpo]\nadapter = \"x\"\n");
    check(&text, line_of(&text, "[backend.wgpo]"), &["unknown backend `wgpo`", "wgpu"]);
    let text = format!("{base}\n[backend.cpu]\nthreads = 4\n");
    check(&text, line_of(&text, "[backend.cpu]"), &["unknown option `threads`", "takes no options"]);
    let text = format!("{base}\n[backend.wgpu]\nbackends = \"metal\"\n");
    if kairos_pathtracer::registry().backend("wgpu").is_some() {
        check(&text, line_of(&text, "[backend.wgpu]"), &["\"metal\"", "vulkan"]);
    }
}

#[test]
fn kinds_and_not_kinds_together() {
    let t =
        fig7().replacen(r#"class = "gtx-titan-x", memory = "gpu""#, r#"class = "gtx-titan-x", memory = "gpu", kinds = ["a"], not_kinds = ["b"]"#, 1);
    check(&t, line_of(&t, r#"not_kinds"#), &["both `kinds` and `not_kinds`", "keep one"]);
}
