//! The `mission` tool: plan surveys, convert and inspect plan files, and
//! move plans to and from vehicles. Each subcommand lives in its own
//! module under `mission::cli`; this file only dispatches.

use std::error::Error;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use mission::cli;

#[derive(Debug, Parser)]
#[command(
    name = "mission",
    version,
    about = "Survey missions: plan, convert, inspect, upload, download, report"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Plan a lawnmower survey of an area for one boat or a formation.
    Survey(cli::survey::SurveyArgs),
    /// Convert between .plan, .waypoints, .geojson, .kml (and .svg out).
    Convert(cli::convert::ConvertArgs),
    /// Length, waypoints, time and coverage of a plan.
    Info(cli::info::InfoArgs),
    /// Send a plan to a vehicle.
    Upload(cli::upload::UploadArgs),
    /// Fetch a vehicle's plans into a file.
    Download(cli::download::DownloadArgs),
    /// The survey report of sounding logs and tlogs: depth grid, coverage, pictures.
    Report(cli::report::ReportArgs),
}

fn main() -> ExitCode {
    let args = Cli::parse();
    let result: Result<(), Box<dyn Error>> = match &args.command {
        Command::Survey(a) => cli::survey::run(a),
        Command::Convert(a) => cli::convert::run(a),
        Command::Info(a) => cli::info::run(a),
        Command::Upload(a) => cli::upload::run(a).map_err(Into::into),
        Command::Download(a) => cli::download::run(a).map_err(Into::into),
        Command::Report(a) => cli::report::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mission: error: {e}");
            ExitCode::FAILURE
        }
    }
}
