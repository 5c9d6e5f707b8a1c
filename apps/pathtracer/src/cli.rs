//! The `kairos` command line (DESIGN.md lists the whole contract).

use clap::{Parser, Subcommand};
use kairos_runtime::ClusterSpec;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "kairos", version, about = "Out-of-core path tracing on a heterogeneous task runtime")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene (the embedded default scene when none is given).
    Render {
        scene: Option<PathBuf>,
        /// Scheduling policy; `help` lists them.
        #[arg(long, default_value = "gmb")]
        scheduler: String,
    },
    /// Cluster specs.
    Spec {
        #[command(subcommand)]
        what: SpecCommand,
    },
}

#[derive(Subcommand, Debug)]
pub enum SpecCommand {
    /// Validate a cluster spec and print what it describes.
    Check { spec: PathBuf },
    /// List the backends this build offers and the ones specs may name for simulation.
    Backends,
}

pub fn main(cli: Cli) -> ExitCode {
    let registry = crate::registry();
    match cli.command.unwrap_or(Command::Render { scene: None, scheduler: "gmb".into() }) {
        Command::Render { scheduler, .. } if scheduler == "help" => {
            print!("schedulers:\n{}", registry.scheduler_help());
            ExitCode::SUCCESS
        }
        Command::Render { .. } => {
            eprintln!(
                "kairos: the path tracer is not built yet; the runtime, its schedulers and `kairos spec check` are.\n\
                 Rendering arrives with the path-tracer work (issue 3)."
            );
            ExitCode::from(2)
        }
        Command::Spec { what: SpecCommand::Check { spec } } => match ClusterSpec::load(&spec, &registry) {
            Ok(s) => {
                print!("{}", s.summary(&registry));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Spec { what: SpecCommand::Backends } => {
            print!("backends:\n{}", registry.backend_help());
            ExitCode::SUCCESS
        }
    }
}
