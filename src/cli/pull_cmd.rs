//! `eecpp pull`: after landing, copies every closed flight (and the fit
//! history and calibration) from one drone or a fleet into a fleet store on
//! the ground, with a progress bar per drone and a summary.

use anyhow::{Result, anyhow, bail};
use clap::Args;
use eecpp::http_client::{Endpoint, Scheme};
use eecpp::pull::fleet_file::{self, Drone};
use eecpp::pull::{DroneSummary, Progress, PullOptions, fleet_store, pull_drone};
use eecpp::tls_pin::Fingerprint;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PullArgs {
    /// Drones to pull: `https://HOST:PORT`, `NAME=https://HOST:PORT`, or a
    /// NAME from the fleet file (none: every drone in it).
    pub drones: Vec<String>,
    /// The fleet store to pull into (made if missing).
    #[arg(long)]
    pub to: PathBuf,
    /// The fleet file naming each drone's address, token and fingerprint.
    #[arg(long)]
    pub fleet: Option<PathBuf>,
    /// Bearer token for drones given by address (a read-only one will do).
    #[arg(long, env = "EECPP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Certificate fingerprint for a drone given by https address.
    #[arg(long, env = "EECPP_FINGERPRINT")]
    pub fingerprint: Option<String>,
    /// Attempts per file (a cut transfer resumes; a bad copy is fetched again).
    #[arg(long, default_value_t = 4)]
    pub attempts: u32,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A drone given by address: named after its host and port.
fn by_address(text: &str, args: &PullArgs) -> Result<Drone> {
    let (name, url) = match text.split_once('=') {
        Some((n, u)) => (n.to_string(), u),
        None => (String::new(), text),
    };
    let mut endpoint = Endpoint::parse(url).map_err(|e| anyhow!("drone {e}"))?;
    let name = if name.is_empty() {
        format!("{}-{}", endpoint.host.replace(':', "_"), endpoint.port)
    } else {
        name
    };
    fleet_store::check_name(&name).map_err(|e| anyhow!(e))?;
    endpoint.token = args.token.clone();
    if endpoint.scheme == Scheme::Https {
        endpoint.pin = args
            .fingerprint
            .as_deref()
            .map(Fingerprint::parse)
            .transpose()
            .map_err(|e| anyhow!("--fingerprint: {e}"))?;
    }
    Ok(Drone { name, endpoint })
}

fn drones(args: &PullArgs) -> Result<Vec<Drone>> {
    let fleet = match &args.fleet {
        Some(p) => fleet_file::load(p).map_err(|e| anyhow!(e))?,
        None => Vec::new(),
    };
    if args.drones.is_empty() {
        if fleet.is_empty() {
            bail!("name the drones to pull (https://HOST:PORT, NAME=URL) or give --fleet FILE");
        }
        return Ok(fleet);
    }
    let mut out: Vec<Drone> = Vec::new();
    for d in &args.drones {
        let drone = if d.contains("://") {
            by_address(d, args)?
        } else {
            fleet.iter().find(|f| f.name == *d).cloned().ok_or_else(|| {
                anyhow!(
                    "drone '{d}' is neither an address (https://HOST:PORT) nor a name in {}",
                    args.fleet
                        .as_ref()
                        .map_or("a fleet file (--fleet)".into(), |p| p.display().to_string())
                )
            })?
        };
        if out.iter().any(|o| o.name == drone.name) {
            bail!("drone '{}' is named twice", drone.name);
        }
        out.push(drone);
    }
    Ok(out)
}

struct Bar(ProgressBar);

impl Progress for Bar {
    fn begin(&self, total: u64) {
        self.0.set_length(total);
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn note(&self, msg: &str) {
        self.0.set_message(msg.to_string());
    }
}

pub fn run(args: &PullArgs) -> Result<()> {
    let drones = drones(args)?;
    fleet_store::create(&args.to).map_err(|e| anyhow!(e))?;
    let bars = MultiProgress::with_draw_target(if args.json {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    });
    let style =
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {bytes:>9}/{total_bytes:<9} {msg}")
            .map_err(|e| anyhow!("progress bar: {e}"))?
            .progress_chars("=> ");
    let opts = PullOptions { attempts: args.attempts.max(1) };
    let summaries: Vec<DroneSummary> = std::thread::scope(|scope| {
        let handles: Vec<_> = drones
            .iter()
            .map(|d| {
                let bar = bars
                    .add(ProgressBar::new(0).with_style(style.clone()).with_prefix(d.name.clone()));
                let to = args.to.clone();
                scope.spawn(move || {
                    let s = pull_drone(d, &to, opts, &Bar(bar.clone()));
                    bar.finish_with_message(if s.complete() { "done" } else { "incomplete" });
                    s
                })
            })
            .collect();
        handles
            .into_iter()
            .zip(&drones)
            .map(|(h, d)| {
                h.join().unwrap_or_else(|_| DroneSummary {
                    name: d.name.clone(),
                    error: Some("the pull thread failed".into()),
                    ..DroneSummary::default()
                })
            })
            .collect()
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summaries)?);
    } else {
        print_summary(&summaries, &args.to);
    }
    let incomplete: Vec<&str> =
        summaries.iter().filter(|s| !s.complete()).map(|s| s.name.as_str()).collect();
    if incomplete.is_empty() {
        Ok(())
    } else {
        Err(super::Incomplete(format!(
            "not everything was pulled from {} (see above); run the pull again",
            incomplete.join(", ")
        ))
        .into())
    }
}

fn print_summary(summaries: &[DroneSummary], to: &std::path::Path) {
    for s in summaries {
        if let Some(e) = &s.error {
            println!("{:>12}  FAILED: {e}", s.name);
            continue;
        }
        println!(
            "{:>12}  {} flight(s) pulled {:?}, {} already here, {} KiB in {:.1} s{}{}{}",
            s.name,
            s.pulled.len(),
            s.pulled,
            s.already,
            s.bytes / 1024,
            s.seconds,
            if s.open.is_empty() {
                String::new()
            } else {
                format!("; still flying: {:?} (pull again after landing)", s.open)
            },
            if s.retries.resumed + s.retries.corrupt > 0 {
                format!(
                    "; {} resumed after a cut, {} refetched after a bad copy",
                    s.retries.resumed, s.retries.corrupt
                )
            } else {
                String::new()
            },
            if s.calibration { "; calibration copied" } else { "" },
        );
        for f in &s.failed {
            println!("{:>12}  flight {}: {}", "", f.flight, f.reason);
        }
        for w in &s.warnings {
            println!("{:>12}  warning: {w}", "");
        }
    }
    println!("fleet store {} (eecpp logs --store {} list)", to.display(), to.display());
}
