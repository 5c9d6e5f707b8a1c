//! The `kairos` command line (DESIGN.md lists the whole contract).

use crate::block::SceneBlock;
use crate::render::{Blocks, RenderSettings, Request, SceneView, render_requests};
use crate::scene::RenderDefaults;
use clap::{Parser, Subcommand};
use kairos_runtime::{ClockKind, ClusterSpec, RunOptions, Seconds};
use std::path::PathBuf;
use std::process::ExitCode;

/// Writes a line to stdout; a closed pipe (`kairos compare a b | head -1`) is not an error.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

/// The spec of this kind of machine, built in so `kairos render` needs no files.
const WORKSTATION: &str = include_str!("../../../specs/clusters/workstation.toml");
/// The same machine with a block store on its disk, read on demand: the default for stores.
const WORKSTATION_DISK: &str = include_str!("../../../specs/clusters/workstation-disk.toml");

#[derive(Parser, Debug)]
#[command(name = "kairos", version, about = "Out-of-core path tracing on a heterogeneous task runtime")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The ray kernel: obvhs (pure Rust, the default) or embree (a build with
    /// `--features embree`, which needs libembree-dev).
    #[arg(long, global = true, value_enum, default_value_t = crate::kernel::Tracer::Obvhs)]
    pub kernel: crate::kernel::Tracer,
}

#[derive(clap::Args, Debug, Clone)]
pub struct RenderArgs {
    /// A scene file or a block store (`kairos scene build`); none: the embedded Cornell box
    /// with the Stanford bunny.
    pub scene: Option<PathBuf>,
    /// Samples per pixel [default: the scene's, else 16].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub spp: Option<u32>,
    /// Image size, WIDTHxHEIGHT [default: the scene's, else 256x256].
    #[arg(long, value_parser = parse_res)]
    pub res: Option<(u32, u32)>,
    /// Maximum path segments (Mitsuba's max_depth; -1: unlimited) [default: the scene's, else 5].
    #[arg(long, allow_hyphen_values = true, value_parser = clap::value_parser!(i32).range(-1..))]
    pub max_depth: Option<i32>,
    /// Sets a Mitsuba scene's `<default name=NAME>` parameter, e.g. `-D spp=64`.
    #[arg(short = 'D', long = "define", value_parser = parse_define)]
    pub defines: Vec<(String, String)>,
    /// Scene blocks (median-split kd-tree) for a scene partitioned in memory [default: the
    /// fewest that fit the cluster's memories: one for a scene that fits]; a block store's
    /// are fixed when it is built.
    #[arg(long, value_parser = parse_blocks)]
    pub blocks: Option<usize>,
    /// Cluster spec; default: this machine (two CPU workers), with a block store read from
    /// its disk on demand (specs/clusters/workstation-disk.toml).
    #[arg(long)]
    pub cluster: Option<PathBuf>,
    /// Caps the host RAM that scene blocks, ray queues and films may take, e.g. `2GiB`
    /// (the cluster must have one host memory). The process's peak resident memory stays
    /// within it plus a fixed overhead (README: Out of core).
    #[arg(long)]
    pub mem_budget: Option<kairos_runtime::Bytes>,
    /// Scheduling policy; `help` lists them.
    #[arg(long, default_value = "gmb")]
    pub scheduler: String,
    #[arg(long, default_value = "real")]
    pub clock: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output image: .exr or .pfm (linear radiance), .png (sRGB).
    #[arg(long, default_value = "kairos.png")]
    pub out: PathBuf,
    /// Write the run's JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write a Chrome/Perfetto trace here.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// The planning horizon k in seconds (Sec. 4.2): devices are planned this far ahead.
    #[arg(long, default_value_t = 2.0)]
    pub horizon: f64,
    /// GMB's batch factor: a job that must fetch a block waits while its run would take less
    /// than this many times the fetch, unless the disk or link would otherwise idle (0: off,
    /// the paper's GMB).
    #[arg(long, default_value_t = 1.0)]
    pub batch: f64,
    /// Depth of job prediction (Sec. 5.2; 0: off).
    #[arg(long, default_value_t = 0)]
    pub predict_depth: usize,
    /// Image requests in flight at once: client k sees the scene from its camera orbited by
    /// 5·k degrees about the target, with seed SEED + k; its image goes to OUT-k.EXT.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub clients: u16,
    /// Each traced ray stands for this many rays: queues declare this many times their
    /// bytes to the timing model and channels (for the virtual clock; the image is the same).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub ray_weight: u64,
    /// Scene blocks declare this many times their bytes (to capacities and channels), to
    /// model blocks of the paper's sizes with a smaller real scene.
    #[arg(long, default_value_t = 1.0)]
    pub block_scale: f64,
    /// On the virtual clock, let devices of these backends (e.g. `wgpu`) run the host
    /// kernels as stand-ins, so a simulated cluster's GPUs take work before their kernels exist.
    #[arg(long, value_delimiter = ',')]
    pub stand_in: Vec<String>,
    /// Closed-loop clients: each client asks for its next frame (its camera turned 1° on) when
    /// the last is composed. The report's `steady_rays_per_s` is measured over a window of
    /// this many seconds less `--warmup`, opened at `--warmup` or, later, once as many frames as
    /// clients have been composed (`window_start_s`); clients stream until it closes. Images
    /// are each client's first frame.
    #[arg(long)]
    pub stream: Option<f64>,
    /// On the virtual clock, planning's measured wall time is charged times this (0: planning
    /// is free, to see a schedule's quality apart from its cost; 1: as measured here).
    #[arg(long, default_value_t = 1.0)]
    pub sched_time_scale: f64,
    /// With `--stream`: seconds at the start left out of `steady_rays_per_s` (at least; see
    /// `--stream`).
    #[arg(long, requires = "stream", default_value_t = 0.0)]
    pub warmup: f64,
}

fn parse_res(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 256x256"))?;
    let max = crate::camera::MAX_SIDE;
    let p = |v: &str| v.trim().parse::<u32>().ok().filter(|&n| n > 0 && n <= max).ok_or_else(|| format!("`{v}` is not a size from 1 to {max}"));
    Ok((p(w)?, p(h)?))
}

fn parse_blocks(s: &str) -> Result<usize, String> {
    s.trim()
        .parse::<usize>()
        .ok()
        .filter(|&n| (1..=u16::MAX as usize).contains(&n))
        .ok_or_else(|| format!("`{s}` is not a block count from 1 to 65535"))
}

fn parse_define(s: &str) -> Result<(String, String), String> {
    let (k, v) = s.split_once('=').ok_or_else(|| format!("`{s}` is not NAME=VALUE"))?;
    Ok((k.trim().to_string(), v.trim().to_string()))
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene (the embedded default scene when none is given).
    Render(Box<RenderArgs>),
    /// Compare two images (EXR or PFM): relMSE, MAE and per-channel means, B against reference A.
    Compare {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Run an experiment (specs/experiments/*.toml): DIR/results.json and charts.
    Experiment {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Draw the charts again from DIR/results.json, rendering nothing.
        #[arg(long)]
        replot: bool,
    },
    /// Scenes and block stores.
    Scene {
        #[command(subcommand)]
        what: SceneCommand,
    },
    /// Measure this machine: run each job kind at several sizes on each device class and
    /// each channel at several transfer sizes, fit the timing model by least squares, print
    /// the fit and write a cluster spec with it (for `kairos render --cluster FILE`).
    Calibrate {
        #[arg(long)]
        cluster: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// The scene to run jobs on [default: the embedded default scene].
        #[arg(long)]
        scene: Option<PathBuf>,
    },
    /// Cluster specs.
    Spec {
        #[command(subcommand)]
        what: SpecCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Closest-hit and any-hit rays/s of a ray kernel on one mesh (.ply, .ply.gz).
    Trace {
        mesh: PathBuf,
        /// Whose kernels: cpu (obvhs or Embree, `--kernel`), wgpu (WGSL) or opencl (OpenCL C).
        #[arg(long, default_value = "cpu")]
        backend: String,
        /// A pinhole camera's primary rays instead of random ones.
        #[arg(long, conflicts_with = "incoherent")]
        coherent: bool,
        /// Origins uniform in the bounds, directions uniform on the sphere (the default).
        #[arg(long)]
        incoherent: bool,
        #[arg(long, default_value_t = 1)]
        threads: usize,
        #[arg(long, default_value_t = 1_000_000)]
        rays: usize,
        #[arg(long)]
        json: bool,
        /// Also write the triangles and rays here, for `scripts/embree-bench.sh`.
        #[arg(long)]
        dump: Option<PathBuf>,
    },
}

#[derive(Subcommand, Debug)]
pub enum SceneCommand {
    /// Cut a scene into blocks on disk: a median-split kd-tree of about equal blocks, each
    /// with its own BVH, and a manifest.
    Build {
        /// A scene file, loaded whole.
        #[arg(required_unless_present = "recipe", conflicts_with = "recipe")]
        input: Option<PathBuf>,
        /// A TOML scene whose `[[array]]`s copy real meshes, built block by block without
        /// flattening them (specs/scenes/dragon-museum.toml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Blocks [default: the scene's `[build] blocks`, else 8].
        #[arg(long)]
        blocks: Option<usize>,
        #[arg(long)]
        out: PathBuf,
        /// Sets a Mitsuba scene's `<default name=NAME>` parameter.
        #[arg(short = 'D', long = "define", value_parser = parse_define)]
        defines: Vec<(String, String)>,
    },
    /// Describe a block store or a scene file.
    Info { path: PathBuf },
}

#[derive(Subcommand, Debug)]
pub enum SpecCommand {
    /// Validate a cluster spec and print what it describes.
    Check { spec: PathBuf },
    /// List the backends this build offers and the ones specs may name for simulation.
    Backends,
}

/// Runs (or, with `replot`, draws again) an efficiency experiment; the number of runs.
fn efficiency_experiment(file: &std::path::Path, out: &std::path::Path, replot: bool) -> Result<usize, String> {
    let res = if replot {
        crate::experiment::efficiency::replot(file, out)?
    } else {
        crate::experiment::efficiency::run(file, out, &|r| {
            eprintln!(
                "{} {} at {} spp #{}: {:.2} s, relMSE {:.3e}, efficiency {:.3e}",
                r.scene, r.renderer, r.spp, r.repeat, r.wall_s, r.rel_mse, r.efficiency
            )
        })?
    };
    for q in &res.ratios {
        eprintln!("{} at {} spp: {} / Mitsuba {:.3}", q.scene, q.spp, q.renderer, q.over_mitsuba);
    }
    Ok(res.runs.len())
}

/// Runs a sweep experiment; the number of runs.
fn sweep_experiment(file: &std::path::Path, out: &std::path::Path, registry: &kairos_runtime::Registry) -> Result<usize, String> {
    let res = crate::experiment::run(file, out, registry, &|r| {
        let what = if r.condition.is_empty() { format!("{}={}", r.param, r.value) } else { r.condition.clone() };
        match &r.error {
            Some(e) => eprintln!("{} {what} #{} clients {}: did not finish: {e} ({:.1} s wall)", r.scheduler, r.repeat, r.clients, r.wall_s),
            None => eprintln!(
                "{} {what} #{} clients {}: makespan {:.3} s, {:.3e} weighted rays/s{}, {} jobs, lost {} ({:.1} s wall)",
                r.scheduler,
                r.repeat,
                r.clients,
                r.makespan_s,
                r.weighted_rays_per_s,
                if r.window_unsteady { " (not steady: the stream ended before a frame per client)" } else { "" },
                r.jobs_run,
                r.samples_lost,
                r.wall_s
            ),
        }
    })?;
    Ok(res.runs.len())
}

pub fn main(cli: Cli) -> ExitCode {
    if let Err(e) = crate::kernel::select(cli.kernel) {
        eprintln!("error: --kernel: {e}");
        return ExitCode::FAILURE;
    }
    let registry = crate::registry();
    let default = RenderArgs::parse_from_default();
    match cli.command.unwrap_or(Command::Render(Box::new(default))) {
        Command::Render(a) if a.scheduler == "help" => {
            say_raw!("schedulers:\n{}", registry.scheduler_help());
            ExitCode::SUCCESS
        }
        Command::Render(a) => match run_render(&a, &registry) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Compare { a, b, json } => {
            let r = crate::image_io::read(&a).and_then(|ia| crate::image_io::read(&b).and_then(|ib| crate::image_io::compare(&ia, &ib)));
            match r {
                Ok(c) if json => {
                    say!("{}", serde_json::to_string(&c).expect("serialisable"));
                    ExitCode::SUCCESS
                }
                Ok(c) => {
                    say!("relMSE {:.6e}  MAE {:.6e}", c.rel_mse, c.mae);
                    say!("mean A {:.6} {:.6} {:.6}", c.mean_a[0], c.mean_a[1], c.mean_a[2]);
                    say!("mean B {:.6} {:.6} {:.6}", c.mean_b[0], c.mean_b[1], c.mean_b[2]);
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Bench { what: BenchCommand::Trace { mesh, backend, coherent, incoherent: _, threads, rays, json, dump } } => {
            match crate::mesh::load(&mesh) {
                Ok((m, _)) => {
                    if let Some(p) = &dump
                        && let Err(e) = crate::bench_trace::dump(&m, &crate::bench_trace::rays(&m, rays, coherent), p)
                    {
                        eprintln!("error: {}: {e}", p.display());
                        return ExitCode::FAILURE;
                    }
                    let r = if backend == "cpu" {
                        crate::bench_trace::run(&m, rays, coherent, threads)
                    } else {
                        match crate::bench_trace::run_device(&m, rays, coherent, &backend) {
                            Ok(r) => r,
                            Err(e) => {
                                eprintln!("error: {e}");
                                return ExitCode::FAILURE;
                            }
                        }
                    };
                    if json {
                        say!("{}", serde_json::to_string(&r).expect("serialisable"));
                    } else {
                        let on = match &r.device {
                            Some(d) => format!("{} on {d}", r.backend),
                            None => format!("{} thread(s), kernel {:?}", r.threads, r.kernel),
                        };
                        say!(
                            "{} triangles, {} {} rays, {on}: build {:.3} s; closest hit {:.2} M rays/s ({:.1}% hit), any hit {:.2} M rays/s",
                            r.triangles,
                            r.rays,
                            if r.coherent { "coherent" } else { "incoherent" },
                            r.build_s,
                            r.closest_rays_per_s / 1e6,
                            100.0 * r.hit_fraction,
                            r.any_rays_per_s / 1e6
                        );
                        if let (Some(c), Some(a)) = (r.agree_closest, r.agree_any) {
                            say!("agreement with the CPU kernel: closest hit {:.3}%, any hit {:.3}%", 100.0 * c, 100.0 * a);
                        }
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Experiment { file, out, replot } => {
            if let Err(e) = crate::outputs::check_dir_or_creatable(&out, "--out") {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            let t = std::time::Instant::now();
            let efficiency = crate::experiment::efficiency::is_efficiency(&file);
            let runs = if efficiency {
                efficiency_experiment(&file, &out, replot)
            } else if replot {
                crate::experiment::replot(&file, &out).map(|r| r.runs.len())
            } else {
                sweep_experiment(&file, &out, &registry)
            };
            match runs {
                Ok(n) => {
                    eprintln!("{n} runs in {:.1} s", t.elapsed().as_secs_f64());
                    say!("{}", out.join("results.json").display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Scene { what } => match scene_command(what) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Spec { what: SpecCommand::Check { spec } } => match ClusterSpec::load(&spec, &registry) {
            Ok(s) => {
                say_raw!("{}", s.summary(&registry));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Calibrate { cluster, out, scene } => {
            if let Err(e) = crate::outputs::check_file(&out, "--out") {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
            let t = std::time::Instant::now();
            let r = crate::calibrate::run(&cluster, scene.as_deref(), &registry, &|what| eprintln!("calibrating: {what}"))
                .and_then(|(fit, text)| write_new(&out, &text).map(|()| fit));
            match r {
                Ok(fit) => {
                    say_raw!("{}", fit.summary());
                    eprintln!("calibrated in {:.1} s", t.elapsed().as_secs_f64());
                    say!("{}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Spec { what: SpecCommand::Backends } => {
            say_raw!("backends:\n{}", registry.backend_help());
            ExitCode::SUCCESS
        }
    }
}

impl RenderArgs {
    fn parse_from_default() -> RenderArgs {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: RenderArgs,
        }
        Only::parse_from(["kairos"]).a
    }
}

/// Everything about the arguments that can be checked before the scene is read: a render
/// is never lost to an argument that was wrong from the start.
fn check_render_args(a: &RenderArgs) -> Result<(), String> {
    let ext = a.out.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    if !matches!(ext.as_str(), "png" | "pfm" | "exr") {
        return Err(format!("{}: unknown image format; use .exr, .pfm (linear radiance) or .png (sRGB)", a.out.display()));
    }
    if !(a.block_scale > 0.0 && a.block_scale.is_finite()) {
        return Err(format!("--block-scale {}: give a positive scale", a.block_scale));
    }
    if !(a.horizon > 0.0 && a.horizon.is_finite()) {
        return Err(format!("--horizon {}: give a positive number of seconds", a.horizon));
    }
    if !(a.batch >= 0.0 && a.batch.is_finite()) {
        return Err(format!("--batch {}: give a factor of 0 (off) or more", a.batch));
    }
    if !(a.sched_time_scale >= 0.0 && a.sched_time_scale.is_finite()) {
        return Err(format!("--sched-time-scale {}: give a factor of 0 or more", a.sched_time_scale));
    }
    if let Some(s) = a.stream
        && !(s > 0.0 && s.is_finite() && a.warmup >= 0.0 && a.warmup < s)
    {
        return Err(format!("--stream {s} --warmup {}: give a positive stream and a warm-up shorter than it", a.warmup));
    }
    for k in 0..a.clients as usize {
        crate::outputs::check_file(&client_path(&a.out, k), "--out")?;
    }
    if let Some(p) = &a.report {
        crate::outputs::check_file(p, "--report")?;
    }
    if let Some(p) = &a.trace {
        crate::outputs::check_file(p, "--trace")?;
    }
    Ok(())
}

fn run_render(a: &RenderArgs, registry: &kairos_runtime::Registry) -> Result<(), String> {
    check_render_args(a)?;
    let clock: ClockKind = a.clock.parse()?;
    let (mut view, source, d) = load_scene(a)?;
    let mut spec = match &a.cluster {
        Some(p) => ClusterSpec::load(p, registry).map_err(|e| e.to_string())?,
        None if matches!(source, Source::Store(_)) => {
            ClusterSpec::parse(WORKSTATION_DISK, "specs/clusters/workstation-disk.toml".as_ref(), registry).map_err(|e| e.to_string())?
        }
        None => ClusterSpec::parse(WORKSTATION, "specs/clusters/workstation.toml".as_ref(), registry).map_err(|e| e.to_string())?,
    };
    if let Some(b) = a.mem_budget {
        crate::render::cap_host_memory(&mut spec, b)?;
    }
    if !view.lights.any() {
        eprintln!("warning: the scene has no emitting surface and no environment; the image will be black");
    }
    let res = a.res.or(d.resolution).unwrap_or((256, 256));
    let spp = a.spp.or(d.spp).unwrap_or(16);
    let max_depth = a.max_depth.or(d.max_depth).unwrap_or(5);
    if spp == 0 {
        return Err(format!(
            "{}: the scene asks for 0 samples per pixel; give --spp N (N ≥ 1)",
            a.scene.as_deref().unwrap_or("scene".as_ref()).display()
        ));
    }
    if max_depth < -1 {
        return Err(format!(
            "{}: max_depth {max_depth}; give --max-depth -1 (unlimited) or a depth of 0 or more",
            a.scene.as_deref().unwrap_or("scene".as_ref()).display()
        ));
    }
    if (res.0, res.1) != (view.camera.width, view.camera.height) {
        view.camera = view.camera.resized(res.0, res.1).map_err(|e| format!("camera: {e}"))?;
    }
    let done = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut settings = RenderSettings {
        spp,
        max_depth,
        rr_depth: d.rr_depth.unwrap_or(5),
        seed: a.seed,
        progress: Some(done.clone()),
        ray_weight: a.ray_weight,
        block_scale: a.block_scale,
        stream: a.stream.map(|duration| crate::render::Stream { duration, warmup: a.warmup }),
        trace: a.trace.is_some(),
        ..RenderSettings::default()
    };
    let clients = a.clients.max(1);
    let requests = (0..clients)
        .map(|k| {
            let camera = if k == 0 { Ok(view.camera.clone()) } else { view.camera.orbited(5.0 * k as f32) };
            camera.map(|camera| Request { camera, spp, seed: a.seed + k as u64 }).map_err(|e| format!("camera of client {k}: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let blocks: Blocks = match source {
        Source::Store(b) => b,
        Source::Scene(scene) => {
            let n = match a.blocks {
                Some(n) => n,
                None => {
                    let c = crate::render::fitting_blocks(&scene, &spec, &requests, &settings);
                    eprintln!("{} triangles in {} block{}: {}", scene.mesh.triangles.len(), c.blocks, if c.blocks == 1 { "" } else { "s" }, c.why);
                    c.blocks
                }
            };
            let parts = crate::partition::partition(&scene.mesh, n);
            parts.iter().enumerate().map(|(i, p)| SceneBlock::build(&scene, i, p)).collect::<Vec<_>>().into()
        }
    };
    settings.blocks = blocks.len();
    let total = res.0 as u64 * res.1 as u64 * spp as u64 * clients as u64;
    // A stream's length in samples is not known in advance: it counts up.
    let bar = indicatif::ProgressBar::with_draw_target(a.stream.is_none().then_some(total), indicatif::ProgressDrawTarget::stderr());
    let template =
        if a.stream.is_some() { "{elapsed_precise} {pos} samples (streaming)" } else { "{elapsed_precise} [{bar:40}] {pos}/{len} samples" };
    bar.set_style(indicatif::ProgressStyle::with_template(template).expect("a valid template").progress_chars("=> "));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ticker = {
        let (bar, done, stop) = (bar.clone(), done.clone(), stop.clone());
        std::thread::spawn(move || {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                bar.set_position(done.load(std::sync::atomic::Ordering::Relaxed));
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        })
    };
    let mut opts =
        RunOptions { clock, scheduler: a.scheduler.clone(), predict_depth: a.predict_depth, stand_in: a.stand_in.clone(), ..RunOptions::default() };
    opts.sched.horizon = Seconds(a.horizon);
    opts.sched.seed = a.seed;
    opts.sched_time_scale = a.sched_time_scale;
    opts.sched.batch = a.batch;
    let t = std::time::Instant::now();
    let nblocks = settings.blocks;
    let r = render_requests(view, blocks, requests, settings, &spec, registry, &opts);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = ticker.join();
    bar.finish_and_clear();
    let r = r.map_err(|e| e.to_string())?;
    let outs: Vec<PathBuf> = (0..r.images.len()).map(|k| client_path(&a.out, k)).collect();
    // Every output is tried (and rescued) before the first failure is reported.
    let mut failed = Vec::new();
    for (p, img) in outs.iter().zip(&r.images) {
        failed.extend(crate::outputs::write_or_rescue(p, &|p| crate::image_io::write(p, img).map_err(|e| e.to_string())).err());
    }
    if let Some(p) = &a.report {
        let json = serde_json::to_string_pretty(&r.report).map_err(|e| e.to_string())?;
        failed.extend(crate::outputs::write_or_rescue(p, &|p| std::fs::write(p, &json).map_err(|e| format!("{}: {e}", p.display()))).err());
    }
    if let Some(p) = &a.trace {
        let text = r.trace.as_ref().map_or_else(String::new, |t| t.to_string());
        failed.extend(crate::outputs::write_or_rescue(p, &|p| std::fs::write(p, &text).map_err(|e| format!("{}: {e}", p.display()))).err());
    }
    if !failed.is_empty() {
        return Err(failed.join("\nerror: "));
    }
    eprintln!(
        "rendered {}x{} at {} spp in {} block{} with `{}` on `{}` ({} clock): makespan {:.3} s, {} jobs, {:.2} s wall",
        res.0,
        res.1,
        spp,
        nblocks,
        if nblocks == 1 { "" } else { "s" },
        r.report.scheduler,
        r.report.cluster,
        r.report.clock,
        r.report.makespan_s,
        r.report.jobs_run,
        t.elapsed().as_secs_f64()
    );
    for line in io_summary(&r.report).into_iter().chain(device_shares(&r.report)) {
        eprintln!("{line}");
    }
    if let Some(steady) = r.report.app.get("steady_rays_per_s").and_then(|v| v.as_f64()) {
        eprintln!(
            "stream: {} frames composed; {:.3} M rays/s in the window from {:.3} s{} ({:.3} M over the whole run)",
            r.report.app["frames_completed"],
            steady / 1e6,
            r.report.app["window_start_s"].as_f64().unwrap_or(a.warmup),
            if r.report.app["window_steady"] == false { ", opened before a frame per client was composed: not steady" } else { "" },
            r.report.app["rays_per_s"].as_f64().unwrap_or(0.0) / 1e6
        );
    }
    for p in &outs {
        say!("{}", p.display());
    }
    Ok(())
}

/// Writes `text` to `path` whole or not at all (through a file beside it).
fn write_new(path: &std::path::Path, text: &str) -> Result<(), String> {
    let tmp = path.with_extension("kairos-partial");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: cannot write: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Where each job kind ran, for the kinds some device ran in a kernel format other than the
/// host's (a GPU backend's): `path jobs: local.gpu 64 in wgsl (100%)`.
fn device_shares(r: &kairos_runtime::Report) -> Vec<String> {
    let split = |key: &str| key.rsplit_once(" (").map(|(k, f)| (k.to_string(), f.trim_end_matches(')').to_string()));
    let mut kinds: Vec<String> = Vec::new();
    for d in &r.devices {
        for (kind, fmt) in d.jobs_by_kind.keys().filter_map(|k| split(k)) {
            if fmt != kairos_runtime::KernelFormat::HOST.name() && !kinds.contains(&kind) {
                kinds.push(kind);
            }
        }
    }
    kinds.sort();
    kinds
        .iter()
        .map(|kind| {
            let mut parts = Vec::new();
            for d in &r.devices {
                for (key, &n) in &d.jobs_by_kind {
                    if let Some((k, fmt)) = split(key)
                        && &k == kind
                    {
                        parts.push((d.name.clone(), fmt, n));
                    }
                }
            }
            let total: u64 = parts.iter().map(|p| p.2).sum();
            let parts: Vec<String> = parts
                .iter()
                .map(|(dev, fmt, n)| {
                    let how = if fmt == kairos_runtime::KernelFormat::HOST.name() { String::new() } else { format!(" in {fmt}") };
                    format!("{dev} {n}{how} ({:.0}%)", 100.0 * *n as f64 / total.max(1) as f64)
                })
                .collect();
            format!("{kind} jobs: {}", parts.join(", "))
        })
        .collect()
}

/// What a run read and how its memories did as caches, for runs that read a disk.
fn io_summary(r: &kairos_runtime::Report) -> Vec<String> {
    let mut out = Vec::new();
    for c in r.channels.iter().filter(|c| c.io_bytes > 0) {
        let s = c.busy_s.max(1e-9);
        out.push(format!(
            "channel {}: read {:.1} MiB in {} transfers, {:.1} s busy ({:.0} MB/s while reading, {:.0}% of the makespan)",
            c.name,
            c.io_bytes as f64 / (1 << 20) as f64,
            c.transfers,
            c.busy_s,
            c.io_bytes as f64 / s / 1e6,
            100.0 * c.busy_s / r.makespan_s.max(1e-9)
        ));
    }
    if out.is_empty() {
        return out;
    }
    for m in r.memories.iter().filter(|m| m.block_reads > 0) {
        out.push(format!(
            "memory {}: {} of {} block reads hit ({:.1}%), peak {} of {}",
            m.name,
            m.block_reads - m.block_misses,
            m.block_reads,
            100.0 * m.hit_rate,
            kairos_runtime::Bytes(m.peak_bytes),
            kairos_runtime::Bytes(m.capacity_bytes)
        ));
    }
    let rays = r.app.get("rays_per_s").and_then(|v| v.as_f64()).unwrap_or(0.0);
    out.push(format!("{:.3} M rays/s; peak resident memory {}", rays / 1e6, kairos_runtime::Bytes(r.peak_rss_bytes)));
    out
}

/// Where client `k`'s image goes: OUT itself for the first, OUT-k.EXT for the others.
fn client_path(out: &std::path::Path, k: usize) -> PathBuf {
    if k == 0 {
        return out.to_owned();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = out.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    out.with_file_name(format!("{stem}-{k}{ext}"))
}

/// Where a render's blocks come from.
enum Source {
    /// A block store, its blocks fixed when it was built.
    Store(Blocks),
    /// A scene in memory, to partition once the cluster is known.
    Scene(Box<crate::scene::Scene>),
}

/// The scene to render: a block store, or a scene loaded (or the default).
fn load_scene(a: &RenderArgs) -> Result<(SceneView, Source, RenderDefaults), String> {
    if let Some(dir) = a.scene.as_deref().filter(|p| crate::store::is_store(p)) {
        if a.blocks.is_some() {
            return Err(format!("{}: a block store's blocks are fixed when it is built; drop --blocks or rebuild it", dir.display()));
        }
        let m = crate::store::open(dir).map_err(|e| e.to_string())?;
        let view = m.view()?;
        let d = m.defaults.clone();
        return Ok((view, Source::Store(Blocks::Store { dir: dir.to_owned(), manifest: std::sync::Arc::new(m) }), d));
    }
    let scene = match &a.scene {
        Some(p) => crate::scene::load(p, &a.defines).map_err(|e| e.to_string())?,
        None => crate::scene::default_scene(256, 256).map_err(|e| format!("camera: {e}"))?,
    };
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let d = scene.defaults.clone();
    let view = SceneView { materials: scene.materials.clone(), lights: scene.lights.clone(), camera: scene.camera.clone() };
    Ok((view, Source::Scene(Box::new(scene)), d))
}

fn scene_command(what: SceneCommand) -> Result<(), String> {
    match what {
        SceneCommand::Build { recipe: Some(recipe), blocks, out, .. } => {
            let t = std::time::Instant::now();
            let r = crate::scene::toml_scene::load_recipe(&recipe).map_err(|e| e.to_string())?;
            for w in &r.scene.warnings {
                eprintln!("warning: {w}");
            }
            let n = blocks.or(r.blocks).unwrap_or(8);
            let copies: u64 = r.arrays.iter().map(|a| a.mesh.triangles.len() as u64 * a.to_world.len() as u64).sum();
            let total = r.scene.mesh.triangles.len() as u64 + copies;
            let loaded = t.elapsed().as_secs_f64();
            let bar = indicatif::ProgressBar::with_draw_target(Some(total), indicatif::ProgressDrawTarget::stderr());
            bar.set_style(
                indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {human_pos}/{human_len} triangles, {msg} (eta {eta})")
                    .expect("a valid template")
                    .progress_chars("=> "),
            );
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            let built = crate::recipe::build(&r, &recipe, n, &out, threads, &|done, of, tris| {
                bar.set_position(tris);
                bar.set_message(format!("{done}/{of} blocks"));
            })
            .map_err(|e| e.to_string())?;
            bar.finish_and_clear();
            let m = &built.manifest;
            if built.dropped > 0 {
                eprintln!("warning: {}: {} triangles placed with zero area dropped", recipe.display(), built.dropped);
            }
            let bytes: u64 = m.blocks.iter().map(|b| b.file_bytes).sum();
            eprintln!(
                "{} triangles in {} blocks, {:.1} MiB on disk ({:.1} MiB in memory); read in {loaded:.2} s, built in {:.1} s",
                m.triangles,
                m.blocks.len(),
                bytes as f64 / (1 << 20) as f64,
                m.blocks.iter().map(|b| b.bytes).sum::<u64>() as f64 / (1 << 20) as f64,
                t.elapsed().as_secs_f64() - loaded
            );
            say!("{}", out.display());
            Ok(())
        }
        SceneCommand::Build { input, blocks, out, defines, .. } => {
            let input = input.expect("clap requires the input without --recipe");
            let t = std::time::Instant::now();
            let scene = crate::scene::load(&input, &defines).map_err(|e| e.to_string())?;
            for w in &scene.warnings {
                eprintln!("warning: {w}");
            }
            let blocks = blocks.unwrap_or(8);
            let loaded = t.elapsed().as_secs_f64();
            let bar = indicatif::ProgressBar::with_draw_target(Some(blocks as u64), indicatif::ProgressDrawTarget::stderr());
            bar.set_style(
                indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} blocks")
                    .expect("a valid template")
                    .progress_chars("=> "),
            );
            let m = crate::store::build(&scene, &input, blocks, &out, &|done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            })
            .map_err(|e| e.to_string())?;
            bar.finish_and_clear();
            let bytes: u64 = m.blocks.iter().map(|b| b.file_bytes).sum();
            eprintln!(
                "{} triangles in {} blocks, {:.1} MiB; loaded in {loaded:.2} s, built in {:.2} s",
                m.triangles,
                m.blocks.len(),
                bytes as f64 / (1 << 20) as f64,
                t.elapsed().as_secs_f64() - loaded
            );
            say!("{}", out.display());
            Ok(())
        }
        SceneCommand::Info { path } if crate::store::is_store(&path) => {
            say_raw!("{}", crate::store::open(&path).map_err(|e| e.to_string())?.summary());
            Ok(())
        }
        SceneCommand::Info { path } => {
            let s = crate::scene::load(&path, &[]).map_err(|e| e.to_string())?;
            let (lo, hi) = s.mesh.bounds();
            let c = s.camera.describe();
            say!(
                "{}: {} triangles, {} vertices, {} materials, {} emitting triangles",
                path.display(),
                s.mesh.triangles.len(),
                s.mesh.positions.len(),
                s.materials.len(),
                s.lights.triangles.len()
            );
            say!("bounds [{:.3} {:.3} {:.3}] - [{:.3} {:.3} {:.3}]", lo.x, lo.y, lo.z, hi.x, hi.y, hi.z);
            say!("camera at {} looking at {}, {}° along {:?}, {}x{}", c.origin, c.target, c.fov_deg, c.axis, c.width, c.height);
            for w in &s.warnings {
                say!("warning: {w}");
            }
            Ok(())
        }
    }
}
