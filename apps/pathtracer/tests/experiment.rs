//! `kairos experiment`: the results schema, no lost samples, charts a person can open, and
//! bad experiment files named.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn kairos(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_kairos")).args(args).current_dir(root()).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn spec(body: &str) -> String {
    let cluster = root().join("specs/clusters/two-memories.toml");
    format!("name = \"tiny\"\ntitle = \"Tiny sweep\"\ncluster = \"{}\"\nclock = \"real\"\nresolution = [12, 12]\nspp = 2\n{body}", cluster.display())
}

#[test]
fn an_experiment_writes_its_schema_and_charts() {
    let dir = std::env::temp_dir().join(format!("kairos-experiment-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("tiny.toml");
    std::fs::write(&file, spec("schedulers = [\"gmb\", \"navratil-loadonce\"]\nrepeats = 2\nsweep = { param = \"predict_depth\", values = [0, 1] }\nchart = { y = \"makespan_s\" }\n")).unwrap();
    let out = dir.join("out");
    let (code, stdout, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stdout.trim(), out.join("results.json").to_str().unwrap());
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(r["schema"], 1);
    for k in ["experiment", "title", "scene", "scene_triangles", "blocks", "block_bytes", "cluster", "clock", "resolution", "spp"] {
        assert!(!r[k].is_null(), "results.json lacks `{k}`");
    }
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2 * 2 * 2, "schedulers × values × repeats");
    for run in runs {
        for k in [
            "scheduler",
            "param",
            "value",
            "repeat",
            "makespan_s",
            "rays",
            "rays_per_s",
            "samples_requested",
            "samples_accumulated",
            "jobs_run",
            "bytes_moved",
            "scheduler_s",
            "prediction_accuracy",
            "wall_s",
        ] {
            assert!(!run[k].is_null(), "a run lacks `{k}`: {run}");
        }
        assert_eq!(run["samples_lost"], 0, "{run}");
        assert_eq!(run["samples_requested"], 12 * 12 * 2);
        assert!(run["makespan_s"].as_f64().unwrap() > 0.0);
    }
    let svg = std::fs::read_to_string(out.join("chart.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<&str> = doc.descendants().filter_map(|n| n.text()).map(str::trim).collect();
    assert!(texts.contains(&"Tiny sweep") && texts.contains(&"gmb") && texts.contains(&"navratil-loadonce"), "{texts:?}");
    let png = std::fs::read(out.join("chart.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_experiment_files_are_named() {
    let dir = std::env::temp_dir().join(format!("kairos-experiment-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ok_rest = "sweep = { param = \"spp\", values = [1] }\nchart = { y = \"rays\" }\n";
    for (name, body, want) in [
        ("field.toml", format!("schedulers = [\"gmb\"]\ncolour = 3\n{ok_rest}"), "unknown field"),
        (
            "param.toml",
            "schedulers = [\"gmb\"]\nsweep = { param = \"devices\", values = [1] }\nchart = { y = \"rays\" }\n".to_string(),
            "sweep param `devices`",
        ),
        ("sched.toml", format!("schedulers = [\"fastest\"]\n{ok_rest}"), "unknown scheduler `fastest`"),
        ("empty.toml", format!("schedulers = []\n{ok_rest}"), "at least one scheduler"),
        ("nodes.toml", "schedulers = [\"gmb\"]\nsweep = { param = \"nodes\", values = [1] }\nchart = { y = \"rays\" }\n".to_string(), "node_sets"),
        (
            "who.toml",
            "schedulers = [\"gmb\"]\nsweep = { param = \"nodes\", node_sets = [[\"Z\"]] }\nchart = { y = \"rays\" }\n".to_string(),
            "no node `Z`",
        ),
    ] {
        let file = dir.join(name);
        std::fs::write(&file, spec(&body)).unwrap();
        let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
        assert_eq!(code, 1, "{name}: {err}");
        assert!(err.contains(name) && err.contains(want), "{name}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sweep_over_nodes_runs_on_each_subset() {
    let dir = std::env::temp_dir().join(format!("kairos-experiment-nodes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("nodes.toml");
    let cluster = root().join("specs/clusters/hpg17-fig7.toml");
    let body = format!(
        "name = \"n\"\ntitle = \"Nodes\"\ncluster = \"{}\"\nclock = \"virtual\"\nresolution = [8, 8]\nspp = 1\nschedulers = [\"gmb\"]\n\
         sweep = {{ param = \"nodes\", node_sets = [[\"A1\"], [\"A1\", \"B\"]] }}\nchart = {{ y = \"rays_per_s\" }}\n",
        cluster.display()
    );
    std::fs::write(&file, body).unwrap();
    let out = dir.join("out");
    let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.iter().map(|x| x["cluster"].as_str().unwrap()).collect::<Vec<_>>(), ["hpg17-fig7[A1]", "hpg17-fig7[A1+B]"]);
    assert_eq!(runs.iter().map(|x| x["value"].as_f64().unwrap()).collect::<Vec<_>>(), [1.0, 2.0]);
    assert!(runs.iter().all(|x| x["samples_lost"] == 0));
    let _ = std::fs::remove_dir_all(&dir);
}
