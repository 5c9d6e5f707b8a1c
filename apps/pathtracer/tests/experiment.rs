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
    for k in [
        "experiment",
        "title",
        "scene",
        "scene_triangles",
        "blocks",
        "block_bytes",
        "block_scale",
        "declared_block_bytes",
        "ray_weight",
        "cluster",
        "clock",
        "resolution",
        "spp",
    ] {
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
            "clients",
            "peak",
            "finished",
            "weighted_rays_per_s",
            "makespan_vs_gmb",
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
    assert!(
        texts.iter().any(|t| t.starts_with("Tiny sweep [scene default, blocks x1, rays x1]"))
            && texts.contains(&"gmb")
            && texts.contains(&"navratil-loadonce"),
        "{texts:?}"
    );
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

fn run_experiment(tag: &str, body: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("kairos-experiment-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(format!("{tag}.toml"));
    std::fs::write(&file, body).unwrap();
    let out = dir.join("out");
    let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert!(std::fs::read(out.join("chart.png")).unwrap().starts_with(b"\x89PNG"));
    // `--replot` draws the chart again from the results alone, and keeps them.
    std::fs::remove_file(out.join("chart.png")).unwrap();
    let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--replot"]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(out.join("chart.png")).unwrap().starts_with(b"\x89PNG"));
    let again: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(again["runs"].as_array().map(|a| a.len()), r["runs"].as_array().map(|a| a.len()));
    let _ = std::fs::remove_dir_all(&dir);
    r
}

fn virtual_spec(body: &str) -> String {
    let cluster = root().join("specs/clusters/hpg17-fig7.toml");
    format!(
        "name = \"v\"\ntitle = \"Virtual\"\ncluster = \"{}\"\nclock = \"virtual\"\nresolution = [8, 8]\nspp = 1\nstand_in = [\"wgpu\"]\nray_weight = 10\n{body}",
        cluster.display()
    )
}

#[test]
fn peak_load_search_stops_when_throughput_stops_rising_twice_and_marks_one_peak() {
    let r = run_experiment(
        "peak",
        &virtual_spec(
            "schedulers = [\"gmb\", \"round-robin\"]\npeak_clients = [1, 2, 4, 8]\n\
             sweep = { param = \"nodes\", node_sets = [[\"A1\", \"B\"]] }\nchart = { y = \"weighted_rays_per_s\" }\n",
        ),
    );
    assert_eq!(r["ray_weight"], 10);
    for sched in ["gmb", "round-robin"] {
        let runs: Vec<&serde_json::Value> = r["runs"].as_array().unwrap().iter().filter(|x| x["scheduler"] == sched).collect();
        let clients: Vec<u64> = runs.iter().map(|x| x["clients"].as_u64().unwrap()).collect();
        assert_eq!(clients, [1, 2, 4, 8][..clients.len()].to_vec(), "{sched}: clients rise in order");
        let y: Vec<f64> = runs.iter().map(|x| x["weighted_rays_per_s"].as_f64().unwrap()).collect();
        // A try is flat when it is less than 5% above the best before it; the search stops
        // at the second flat try in a row, and only there or at the end of the list.
        let flat: Vec<bool> = (0..y.len()).map(|i| i > 0 && y[i] < 1.05 * y[..i].iter().cloned().fold(0.0, f64::max)).collect();
        for i in 1..y.len() - 1 {
            assert!(!(flat[i] && flat[i - 1]), "{sched}: went on after two flat tries: {y:?}");
        }
        if y.len() < 4 {
            assert!(flat[y.len() - 1] && flat[y.len() - 2], "{sched}: stopped while rising: {y:?}");
        }
        let peaks: Vec<f64> = runs.iter().filter(|x| x["peak"] == true).map(|x| x["weighted_rays_per_s"].as_f64().unwrap()).collect();
        assert_eq!(peaks.len(), 1, "{sched}");
        assert_eq!(peaks[0], y.iter().cloned().fold(0.0, f64::max), "{sched}: the peak is the best run");
        for x in &runs {
            assert_eq!(x["samples_lost"], 0);
            let w = x["weighted_rays_per_s"].as_f64().unwrap();
            assert!((w - 10.0 * x["rays_per_s"].as_f64().unwrap()).abs() <= 1e-6 * w);
        }
    }
}

#[test]
fn a_stream_too_short_for_its_clients_ends_the_peak_search_unreached() {
    // Over before a single frame is composed: not a steady window at any client count.
    let r = run_experiment(
        "unsteady",
        &virtual_spec(
            "schedulers = [\"gmb\"]\npeak_clients = [1, 2, 4]\nstream = 0.0001\nwarmup = 0.00005\n\
             sweep = { param = \"nodes\", node_sets = [[\"A1\"]] }\nchart = { y = \"weighted_rays_per_s\" }\n",
        ),
    );
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "the search went on past an unsteady window: {runs:?}");
    assert_eq!(runs[0]["window_unsteady"], true);
    assert_eq!(runs[0]["peak"], true, "with no steady run, the unsteady one stands for the point, marked");
    assert_eq!(runs[0]["peak_reached"], false);
    assert_eq!(runs[0]["samples_lost"], 0);
}

#[test]
fn stability_conditions_each_run_and_relate_to_gmb() {
    let r = run_experiment(
        "stability",
        &virtual_spec(
            "schedulers = [\"gmb\", \"budge\"]\nsweep = { param = \"condition\" }\nchart = { y = \"makespan_vs_gmb\" }\n\
             [[conditions]]\nname = \"plain\"\n\
             [[conditions]]\nname = \"slow\"\nslow_node = \"A1\"\nslow_factor = 10\n\
             [[conditions]]\nname = \"drop\"\nslow_channel = \"A1.ram->\"\nchannel_factor = 100\nchannel_at = 0.001\n\
             [[conditions]]\nname = \"model\"\nmodel_scale = 1.5\n\
             [[conditions]]\nname = \"zoom\"\nzoom = 30\n\
             [[conditions]]\nname = \"tiny k\"\nhorizon = 0.001\n",
        ),
    );
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2 * 6);
    let names: Vec<&str> = runs.iter().take(6).map(|x| x["condition"].as_str().unwrap()).collect();
    assert_eq!(names, ["plain", "slow", "drop", "model", "zoom", "tiny k"]);
    for x in runs {
        assert_eq!(x["finished"], true, "{x}");
        assert_eq!(x["samples_lost"], 0, "{x}");
        let rel = x["makespan_vs_gmb"].as_f64().unwrap();
        let speed = x["throughput_vs_gmb"].as_f64().unwrap();
        if x["scheduler"] == "gmb" {
            assert_eq!(rel, 1.0);
            assert_eq!(speed, 1.0);
        } else {
            assert!(rel > 0.0, "{x}");
            let ours = runs.iter().find(|g| g["scheduler"] == "gmb" && g["condition"] == x["condition"]).unwrap();
            let want = x["weighted_rays_per_s"].as_f64().unwrap() / ours["weighted_rays_per_s"].as_f64().unwrap();
            assert!((speed - want).abs() <= 1e-12 * want, "{x}");
        }
    }
    let plain = runs.iter().find(|x| x["scheduler"] == "gmb" && x["condition"] == "plain").unwrap();
    let slow = runs.iter().find(|x| x["scheduler"] == "gmb" && x["condition"] == "slow").unwrap();
    assert_ne!(plain["makespan_s"], slow["makespan_s"], "the slow node changed the run");
}

#[test]
fn a_memory_too_small_for_a_job_is_a_result_of_the_stability_sweep_not_a_crash() {
    let r = run_experiment(
        "tiny-memory",
        &virtual_spec(
            "schedulers = [\"gmb\"]\nsweep = { param = \"condition\" }\nchart = { y = \"makespan_s\" }\n\
             [[conditions]]\nname = \"plain\"\n\
             [[conditions]]\nname = \"no room\"\nmemory_blocks = 0.01\n",
        ),
    );
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs[0]["finished"], true);
    assert_eq!(runs[1]["finished"], false);
    assert!(runs[1]["error"].as_str().unwrap().len() > 10, "{}", runs[1]);
    assert_eq!(runs[1]["samples_lost"], runs[1]["samples_requested"]);
}

#[test]
fn series_and_slave_to_slave_share_come_with_a_central_database() {
    let cluster = root().join("specs/clusters/hpg17-fig9.toml");
    let r = run_experiment(
        "fig9",
        &format!(
            "name = \"c\"\ntitle = \"Central\"\ncluster = \"{}\"\nclock = \"virtual\"\nresolution = [8, 8]\nspp = 2\nstand_in = [\"wgpu\"]\n\
             schedulers = [\"gmb\"]\nseries_bin = 0.01\nmaster = \"D\"\nwindow_s = 100\nsweep = {{ param = \"clients\", values = [2] }}\n\
             chart = {{ y = \"weighted_rays_per_s\", series = true }}\n",
            cluster.display()
        ),
    );
    let run = &r["runs"][0];
    let series = run["series"].as_array().unwrap();
    assert!(!series.is_empty(), "{run}");
    let peak = series.iter().map(|p| p[1].as_f64().unwrap()).fold(0.0, f64::max);
    assert!(peak > 0.0);
    let t90 = run["time_to_90_s"].as_f64().unwrap();
    assert!(series.iter().any(|p| p[0].as_f64().unwrap() == t90 && p[1].as_f64().unwrap() >= 0.9 * peak));
    let share = run["slave_to_slave_share"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share));
}

#[test]
fn relmse_falls_as_samples_grow() {
    let r = run_experiment(
        "convergence",
        &spec(
            "schedulers = [\"gmb\"]\nreference_spp = 64\nsweep = { param = \"spp\", values = [1, 16] }\nchart = { y = \"rel_mse\", x = \"makespan_s\", log_y = true }\n",
        ),
    );
    let e: Vec<f64> = r["runs"].as_array().unwrap().iter().map(|x| x["rel_mse"].as_f64().unwrap()).collect();
    assert!(e[0] > 2.0 * e[1] && e[1] > 0.0, "{e:?}");
}

/// A memory-budget sweep: an in-core run first, then the budgets, each reading the store
/// from disk, related to the in-core run. (The box's blocks are small beside one tile's
/// rays, so the budgets are shares above 1.)
#[test]
fn a_budget_sweep_reads_the_disk_and_relates_to_in_core() {
    let dir = std::env::temp_dir().join(format!("kairos-budget-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let store = dir.join("store");
    let (code, _, err) = kairos(&["scene", "build", "scenes/cornell-box.toml", "--blocks", "4", "--out", store.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let file = dir.join("budget.toml");
    let text = format!(
        "name = \"budget\"\ntitle = \"Budget\"\nscene = \"{}\"\ncluster = \"{}\"\nclock = \"real\"\nresolution = [24, 24]\nspp = 2\n\
         schedulers = [\"gmb\"]\nsweep = {{ param = \"mem_budget\", values = [4.0, 3.0] }}\nchart = {{ y = \"rays_per_s\" }}\n",
        store.display(),
        root().join("specs/clusters/workstation-disk.toml").display()
    );
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3, "in core, then two budgets");
    let in_core = &runs[0];
    assert_eq!(in_core["condition"], "in-core");
    assert_eq!((in_core["disk_bytes_read"].as_u64(), in_core["mem_budget_bytes"].as_u64()), (Some(0), Some(0)), "in core reads nothing");
    assert!((in_core["vs_in_core"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    let scene = r["declared_block_bytes"].as_u64().unwrap();
    for (run, share) in runs[1..].iter().zip([4.0, 3.0]) {
        assert_eq!(run["samples_lost"], 0);
        assert_eq!(run["mem_budget_bytes"].as_u64().unwrap(), (share * scene as f64).ceil() as u64);
        assert!(run["disk_bytes_read"].as_u64().unwrap() > 0, "a budget run reads its blocks from disk");
        let u = run["disk_utilization"].as_f64().unwrap();
        assert!(u > 0.0 && u <= 1.0, "disk utilisation {u}");
        assert!(run["vs_in_core"].as_f64().unwrap() > 0.0);
        assert!(run["hit_rate"].as_f64().unwrap() > 0.0);
    }
    let svg = std::fs::read_to_string(out.join("chart.svg")).unwrap();
    assert!(svg.contains("gmb in core"), "the in-core run is drawn for reference");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every experiment file the project ships reads (`kairos experiment` would refuse a broken
/// one only after the runs before it).
#[test]
fn every_shipped_experiment_file_reads() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/experiments");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            if kairos_pathtracer::experiment::efficiency::is_efficiency(&p) {
                kairos_pathtracer::experiment::efficiency::load(&p).unwrap_or_else(|e| panic!("{e}"));
            } else {
                kairos_pathtracer::experiment::load(&p).unwrap_or_else(|e| panic!("{e}"));
            }
            n += 1;
        }
    }
    assert!(n >= 10, "{n} experiment files in {}", dir.display());
}

/// The efficiency experiment beside Mitsuba 3, small: the classic Cornell box at 32×32.
/// Both renderers' errors fall with spp, every run is timed, and the ratio and chart exist.
#[test]
#[ignore = "needs Mitsuba 3 (pip install mitsuba==3.9.1); .ci/run runs it"]
fn the_efficiency_experiment_charts_kairos_beside_mitsuba() {
    let dir = std::env::temp_dir().join(format!("kairos-eff-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = root().join("scenes/cbox/cbox.xml");
    let file = dir.join("eff.toml");
    std::fs::write(
        &file,
        format!(
            "kind = \"efficiency\"\nname = \"eff\"\ntitle = \"t\"\nscenes = [{:?}]\nspp = [2, 32]\nreference_spp = 1024\nrepeats = 1\ndefines = {{ res = \"32\" }}\n",
            scene.to_str().unwrap()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let (code, _, err) = kairos(&["experiment", file.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = r["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "two renderers at two spp: {runs:?}");
    for who in ["mitsuba", "kairos obvhs"] {
        let at = |spp: u64| runs.iter().find(|x| x["renderer"] == who && x["spp"] == spp).unwrap_or_else(|| panic!("{who} at {spp}"));
        let (lo, hi) = (at(2), at(32));
        assert!(lo["wall_s"].as_f64().unwrap() > 0.0);
        assert!(hi["rel_mse"].as_f64().unwrap() < 0.5 * lo["rel_mse"].as_f64().unwrap(), "{who}: relMSE falls with spp: {lo} {hi}");
    }
    // At equal spp both estimate the same image: their errors are within 2× of each other.
    let at32: Vec<f64> = runs.iter().filter(|x| x["spp"] == 32).map(|x| x["rel_mse"].as_f64().unwrap()).collect();
    assert!(at32[0] < 2.0 * at32[1] && at32[1] < 2.0 * at32[0], "relMSE at 32 spp: {at32:?}");
    assert_eq!(r["ratios"].as_array().unwrap().len(), 2);
    let svg = std::fs::read_to_string(out.join("chart-cbox.svg")).unwrap();
    assert!(svg.contains("Mitsuba 3") && svg.contains("kairos obvhs"), "both series are drawn");
    let _ = std::fs::remove_dir_all(&dir);
}
