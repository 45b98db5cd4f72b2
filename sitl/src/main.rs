//! `sitl`: the simulator's command line. A thin dispatcher: each subcommand
//! lives in its own module of the library, with its own `Args` and `run`.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "sitl",
    version,
    about = "Simulated survey boats of the seed's AAUSHIP"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: plan a survey, sail it with a fleet in formation under the swarm coordinator, write the bathymetry report.
    Survey(sitl::survey::SurveyArgs),
    /// Run N boats (autopilot + simulated vessel each) speaking MAVLink on UDP and TCP.
    Run(sitl::run::RunArgs),
    /// Open-loop runs of one boat for model verification (CSV), or `--report`.
    Model(sitl::model_cmd::ModelArgs),
    /// Closed-loop estimation: the standard navigation scenarios, their figures and limits.
    NavReport(sitl::nav_report::NavReportArgs),
    /// Closed-loop path-following scenarios (lawnmower, offset start, cross current) and their figures.
    TrackReport(sitl::track_report::TrackReportArgs),
    /// Curves and corners in AUTO (U-turn, rectangle, 30-degree corner): outward excursion over seeded runs.
    PathReport(sitl::path_report::PathReportArgs),
    /// Formation scenarios (potential field, echelon, duckling, failures, FOLLOW, seeded batch) and their figures.
    FormationReport(sitl::formation_report::FormationReportArgs),
    /// Seeded runs of the formation's band-to-band turn against the basin's walls: excursion and separation on truth.
    TurnReport(sitl::turn_report::TurnReportArgs),
    /// One boat as a real autopilot's hardware: its GPS, echosounder and LLI board on pseudo-terminals, in real time.
    Hil(sitl::hil::HilArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Survey(args) => sitl::survey::run(&args),
        Command::Run(args) => sitl::run::run(&args),
        Command::Model(args) => sitl::model_cmd::run(&args),
        Command::NavReport(args) => sitl::nav_report::run(&args),
        Command::TrackReport(args) => sitl::track_report::run(&args),
        Command::PathReport(args) => sitl::path_report::run(&args),
        Command::FormationReport(args) => sitl::formation_report::run(&args),
        Command::TurnReport(args) => sitl::turn_report::run(&args),
        Command::Hil(args) => sitl::hil::run(&args),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("sitl: error: {e:#}");
            std::process::exit(2);
        }
    }
}
