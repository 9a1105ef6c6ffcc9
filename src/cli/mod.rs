//! The `eecpp` command line: argument parsing and output formatting only;
//! the work happens in the library modules.

mod api_client;
mod api_cmds;
mod api_replies;
mod calibrate_cmd;
mod choices;
mod daemon_cmd;
mod draw;
mod gen_map;
mod logs_cmd;
mod mav_cmd;
mod plan_angle;
mod plan_cmd;
mod plan_outputs;
mod plan_report;
mod plan_survey;
mod pull_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "eecpp",
    version,
    about = "Energy-efficient coverage path planning for drone teams",
    long_about = "Plans energy-efficient coverage tours (λ kJ/m + γ kJ/deg of turn) over areas with obstacles, \
                  after Modares et al., \"UB-ANC Planner: Energy Efficient Coverage Path Planning with Multiple Drones\"."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Plan a coverage tour over an area and print (or --json) the result.
    Plan(Box<plan_cmd::PlanArgs>),
    /// Generate a campus-like benchmark map (deterministic for a seed).
    GenMap(gen_map::GenMapArgs),
    /// List, export and plot flights in the energy log.
    Logs(logs_cmd::LogsArgs),
    /// Run the simulated autopilot on a loopback TCP port.
    Sim(mav_cmd::SimArgs),
    /// Talk to an autopilot: status, mission upload/download, fly a mission.
    Mav(mav_cmd::MavArgs),
    /// The onboard daemon (run by systemd on the drone's companion computer).
    Daemon(daemon_cmd::DaemonArgs),
    /// Fly the bundled example with the daemon against the simulated drone, in accelerated time.
    Simulate(daemon_cmd::SimulateArgs),
    /// After landing: copy every closed flight from drones into a fleet store on the ground.
    Pull(pull_cmd::PullArgs),
    /// Ask a running daemon how it is doing.
    Status(api_cmds::StatusArgs),
    /// Ask a running daemon to replan the remaining cells now.
    Replan(api_cmds::StatusArgs),
    /// Give a running daemon its drone's assignment (`drone-<k>.assignment.json` from `plan --out`).
    Assign(api_cmds::AssignArgs),
    /// Calibration flights: plan the paper's patterns, fly them, fit λ and γ, plot.
    Calibrate(calibrate_cmd::CalibrateArgs),
}

/// The async runtime the commands that talk MAVLink or run the daemon use.
fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    use anyhow::Context;
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// Logs to stderr (`EECPP_LOG` filters, e.g. `debug` or `eecpp=trace`);
/// under systemd without colours or timestamps (the journal adds its own).
fn init_logging(default: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_env("EECPP_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    let journal = std::env::var_os("JOURNAL_STREAM").is_some();
    let b = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    // Colours only for a person at a terminal, never into a file or pipe.
    let colour = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = if journal {
        b.with_ansi(false).without_time().with_target(false).try_init()
    } else {
        b.with_ansi(colour).with_target(false).try_init()
    };
}

/// Runs the command line; errors are printed to stderr with exit code 2.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    init_logging(match cli.command {
        Command::Daemon(_) => "info",
        _ => "warn",
    });
    let result = match cli.command {
        Command::Plan(args) => plan_cmd::run(&args),
        Command::GenMap(args) => gen_map::run(&args),
        Command::Logs(args) => logs_cmd::run(&args),
        Command::Sim(args) => mav_cmd::run_sim(&args),
        Command::Mav(args) => mav_cmd::run_mav(&args),
        Command::Daemon(args) => daemon_cmd::run_daemon(&args),
        Command::Simulate(args) => daemon_cmd::run_simulate(&args),
        Command::Pull(args) => pull_cmd::run(&args),
        Command::Status(args) => api_cmds::run_status(&args),
        Command::Replan(args) => api_cmds::run_replan(&args),
        Command::Assign(args) => api_cmds::run_assign(&args),
        Command::Calibrate(args) => calibrate_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A reader that stopped early (`| head`) is not an error.
        Err(e) if e.chain().any(|c| {
            c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
                || c.downcast_ref::<csv::Error>().is_some_and(|x| matches!(x.kind(), csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::BrokenPipe))
        }) => ExitCode::SUCCESS,
        Err(e) => match e.downcast_ref::<Incomplete>() {
            Some(i) => {
                eprintln!("warning: {}", i.0);
                ExitCode::from(3)
            }
            None => {
                eprintln!("error: {e:#}");
                ExitCode::from(2)
            }
        },
    }
}

/// Everything that could be done was done, but something is missing from
/// the output (e.g. a damaged range of a flight log): exit status 3.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Incomplete(pub String);
