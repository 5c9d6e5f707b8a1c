use clap::Parser;

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_env("KAIROS_LOG")).with_writer(std::io::stderr).init();
    kairos_pathtracer::cli::main(kairos_pathtracer::cli::Cli::parse())
}
