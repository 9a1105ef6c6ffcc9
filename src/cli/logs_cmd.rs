//! `eecpp logs`: list, export and plot flights in the energy log, and the
//! fleet report. The store is opened directly; while the daemon holds it,
//! `list` and CSV `export` go through the daemon's API (`EECPP_API`,
//! `EECPP_TOKEN`). A fleet store (`eecpp pull --to DIR`) is read drone by
//! drone: `list` and `report` cover them all, `--drone` picks one.

use anyhow::{Result, anyhow, bail};
use clap::{Args, Subcommand, ValueEnum};
use eecpp::charts::power_chart;
use eecpp::energy::EnergyModel;
use eecpp::store::{SampleRecord, Store, StoreConfig, export};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args, Clone, Debug)]
pub struct LogsArgs {
    /// The energy store directory, or a fleet store made by `eecpp pull`.
    #[arg(long, env = "EECPP_STORE", default_value = "/var/lib/eecpp/store")]
    pub store: PathBuf,
    /// In a fleet store: the drone whose flights to read.
    #[arg(long)]
    pub drone: Option<String>,
    #[command(subcommand)]
    pub command: LogsCommand,
}

#[derive(Subcommand, Clone, Debug)]
pub enum LogsCommand {
    /// List the flights in the store.
    List {
        #[arg(long)]
        json: bool,
    },
    /// Write a flight's samples or segments as CSV or JSON lines.
    Export {
        flight: u64,
        #[arg(long, value_enum, default_value_t = Format::Csv)]
        format: Format,
        #[arg(long, value_enum, default_value_t = What::Samples)]
        what: What,
        /// Write here instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Draw a flight's power and cumulative energy against time (SVG, or PNG when --out ends in .png).
    Plot {
        flight: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Per drone and flight: energy, distance, turns, predicted against
    /// logged energy, and λ and γ fits over time (.html, .svg or .png).
    Report {
        #[arg(long)]
        out: PathBuf,
    },
    /// Test helper: log synthetic samples in real time until killed or done.
    #[command(name = "__writer", hide = true)]
    Writer {
        #[arg(long, default_value_t = 860)]
        rate: u32,
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Limit file sizes (RLIMIT_FSIZE) to simulate a full disk.
        #[arg(long)]
        fsize_limit: Option<u64>,
    },
    /// Test helper: open the store (repairing it) and print what opening found, as JSON.
    #[command(name = "__open", hide = true)]
    Open {
        /// Limit file sizes (RLIMIT_FSIZE) so that repairs cannot be written.
        #[arg(long)]
        fsize_limit: Option<u64>,
    },
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Format {
    Csv,
    Jsonl,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum What {
    Samples,
    Segments,
}

fn open(dir: &std::path::Path) -> Result<Store> {
    let (store, report) = Store::open(StoreConfig { create: false, ..StoreConfig::new(dir) })?;
    if !report.recovered.is_empty() {
        eprintln!(
            "note: closed interrupted flight(s) {:?} with totals recomputed from their samples",
            report.recovered
        );
    }
    if report.index_rebuilt {
        eprintln!("note: the store index would not open; it was rebuilt from the flight logs");
    }
    if report.truncated_bytes > 0 {
        eprintln!(
            "note: cut {} bytes of torn data from the end of flight logs (kept in {})",
            report.truncated_bytes,
            report.torn_kept.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if !report.fits_damaged.is_empty() {
        eprintln!(
            "warning: fits.log: damaged at {} (read past; every intact fit kept)",
            ranges(&report.fits_damaged)
        );
    }
    Ok(store)
}

/// Damaged ranges as `start..end` byte offsets.
fn ranges(d: &[eecpp::store::Damage]) -> String {
    d.iter().map(|d| format!("bytes {}..{}", d.start, d.end)).collect::<Vec<_>>().join(", ")
}

/// While the daemon runs it holds the store: ask the API of the daemon
/// holding *that* store (its address is in the store's lock file).
fn via_api(args: &LogsArgs) -> Result<()> {
    let Some(base) = Store::holder_api(&args.store) else {
        bail!(
            "the energy store {} is held by a process that serves no API (an eecpp logs or calibrate command?); try again when it ends",
            args.store.display()
        );
    };
    let pin = Store::holder_fingerprint(&args.store);
    let api = super::api_client::ApiClient::new(
        &base,
        std::env::var("EECPP_TOKEN").ok(),
        pin.as_deref(),
    )?;
    eprintln!("note: the daemon holds {}; asking its API at {}", args.store.display(), api.base());
    match &args.command {
        LogsCommand::List { json } => {
            let body = api.get("/flights")?;
            if *json {
                println!("{body}");
                return Ok(());
            }
            let flights: Vec<eecpp::store::FlightMeta> = serde_json::from_str(&body)?;
            print_list(&flights);
            Ok(())
        }
        LogsCommand::Export { flight, format: Format::Csv, what, out } => {
            let which = match what {
                What::Samples => "samples",
                What::Segments => "segments",
            };
            let (body, headers) =
                api.get_with_headers(&format!("/flights/{flight}/{which}.csv"))?;
            match out {
                Some(p) => std::fs::write(p, body)
                    .map_err(|e| anyhow!("cannot write {}: {e}", p.display()))?,
                None => print!("{body}"),
            }
            match headers.get(eecpp::daemon::api::DAMAGED.as_str()).and_then(|v| v.to_str().ok()) {
                Some(ranges) => Err(super::Incomplete(format!(
                    "flight {flight}: its log has damaged byte ranges {ranges}; every intact frame was exported"
                ))
                .into()),
                None => Ok(()),
            }
        }
        _ => bail!(
            "the daemon holds the store {} and its API serves only `list` and CSV `export`; stop the daemon (systemctl stop eecpp) for the rest",
            args.store.display()
        ),
    }
}

fn print_list(flights: &[eecpp::store::FlightMeta]) {
    println!(
        "{:>6}  {:>20}  {:>9}  {:>9}  {:>10}  {:>9}  note",
        "flight", "started (UTC)", "duration", "samples", "energy kJ", "bytes"
    );
    for m in flights {
        let t = m.totals.unwrap_or_default();
        println!(
            "{:>6}  {:>20}  {:>9}  {:>9}  {:>10.2}  {:>9}  {}{}",
            m.id,
            eecpp::store::utc_text(m.started_unix_ms),
            format!("{}:{:04.1}", (t.duration_s / 60.0).floor(), t.duration_s % 60.0),
            t.samples,
            t.energy_kj,
            m.bytes,
            if m.recovered { "(recovered) " } else { "" },
            m.note
        );
        if !m.damaged.is_empty() {
            println!(
                "{:>6}  damaged: {} B at {} (read past; every intact frame kept)",
                "",
                m.damaged_bytes(),
                ranges(&m.damaged)
            );
        }
    }
}

/// The error for an export that left out a damaged range.
fn damage_warning(data: &eecpp::store::FlightData) -> Option<super::Incomplete> {
    let m = &data.meta;
    if m.damaged.is_empty() {
        return None;
    }
    let lost = m.totals.map(|t| t.samples.saturating_sub(data.samples.len() as u64));
    Some(super::Incomplete(format!(
        "flight {}: {} B of its log are damaged ({}){}; every intact frame was exported",
        m.id,
        m.damaged_bytes(),
        ranges(&m.damaged),
        lost.map_or(String::new(), |n| format!(", {n} samples lost with them"))
    )))
}

pub fn run(args: &LogsArgs) -> Result<()> {
    if eecpp::pull::fleet_store::is_fleet_store(&args.store) {
        return run_fleet(args);
    }
    if let Some(d) = &args.drone {
        bail!("--drone {d}: {} is a drone's own store, not a fleet store", args.store.display());
    }
    match run_direct(args) {
        Err(e)
            if !matches!(args.command, LogsCommand::Writer { .. } | LogsCommand::Open { .. })
                && e.downcast_ref::<eecpp::store::StoreError>()
                    .is_some_and(|s| matches!(s, eecpp::store::StoreError::Busy { .. })) =>
        {
            via_api(args)
        }
        other => other,
    }
}

/// A fleet store: `list` and `report` over every drone (or `--drone`),
/// the rest on one drone's store.
fn run_fleet(args: &LogsArgs) -> Result<()> {
    use eecpp::pull::fleet_store;
    let all = fleet_store::drones(&args.store).map_err(|e| anyhow!(e))?;
    let chosen: Vec<String> = match &args.drone {
        Some(d) if all.contains(d) => vec![d.clone()],
        Some(d) => bail!(
            "--drone {d}: no such drone in the fleet store {} (it holds: {})",
            args.store.display(),
            all.join(", ")
        ),
        None => all.clone(),
    };
    match &args.command {
        LogsCommand::List { json } => {
            let mut listing = serde_json::Map::new();
            for d in &chosen {
                let store = open(&fleet_store::drone_store(&args.store, d))?;
                let flights = store.flights()?;
                if *json {
                    listing.insert(d.clone(), serde_json::to_value(&flights)?);
                } else {
                    println!("drone {d}");
                    print_list(&flights);
                }
            }
            if *json {
                println!("{}", serde_json::to_string_pretty(&listing)?);
            }
            Ok(())
        }
        LogsCommand::Report { out } => {
            let drones = chosen
                .iter()
                .map(|d| {
                    eecpp::fleet_report::read_drone(d, &fleet_store::drone_store(&args.store, d))
                })
                .collect::<std::result::Result<Vec<_>, String>>()
                .map_err(|e| anyhow!(e))?;
            write_report(&drones, out)
        }
        _ => {
            let [one] = chosen.as_slice() else {
                bail!(
                    "the fleet store {} holds drones {}: say which with --drone NAME",
                    args.store.display(),
                    chosen.join(", ")
                );
            };
            let mut a = args.clone();
            a.store = fleet_store::drone_store(&args.store, one);
            a.drone = None;
            run_direct(&a)
        }
    }
}

/// Writes the fleet report: HTML (chart and tables) or the chart alone.
fn write_report(drones: &[eecpp::fleet_report::DroneReport], out: &std::path::Path) -> Result<()> {
    let svg = eecpp::charts::fleet_chart(drones).map_err(|e| anyhow!("drawing the report: {e}"))?;
    let html = out.extension().is_some_and(|e| e.eq_ignore_ascii_case("html"));
    if html {
        std::fs::write(out, eecpp::fleet_report::html(drones, &svg))
            .map_err(|e| anyhow!("cannot write {}: {e}", out.display()))
    } else {
        eecpp::render::write_picture(out, &svg)
            .map_err(|e| anyhow!("{e} (or .html for the chart with its tables)"))
    }
}

fn run_direct(args: &LogsArgs) -> Result<()> {
    match &args.command {
        LogsCommand::Report { out } => {
            let name = args
                .store
                .parent()
                .and_then(|p| p.file_name())
                .map_or_else(|| "drone".to_string(), |n| n.to_string_lossy().into_owned());
            let d = eecpp::fleet_report::read_drone(&name, &args.store).map_err(|e| anyhow!(e))?;
            write_report(&[d], out)
        }
        LogsCommand::List { json } => {
            let store = open(&args.store)?;
            let flights = store.flights()?;
            for u in store.unreadable() {
                eprintln!("unreadable: {}: {} (left untouched)", u.file.display(), u.reason);
            }
            if *json {
                println!("{}", serde_json::to_string_pretty(&flights)?);
                return Ok(());
            }
            print_list(&flights);
            Ok(())
        }
        LogsCommand::Export { flight, format, what, out } => {
            let store = open(&args.store)?;
            let data = store.read_flight(*flight)?;
            let sink: Box<dyn Write> = match out {
                Some(p) => Box::new(std::io::BufWriter::new(
                    std::fs::File::create(p)
                        .map_err(|e| anyhow!("cannot write {}: {e}", p.display()))?,
                )),
                None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
            };
            match (what, format) {
                (What::Samples, Format::Csv) => export::samples_csv(&data.samples, sink)?,
                (What::Samples, Format::Jsonl) => export::samples_jsonl(&data.samples, sink)?,
                (What::Segments, Format::Csv) => export::segments_csv(&data.segments, sink)?,
                (What::Segments, Format::Jsonl) => export::segments_jsonl(&data.segments, sink)?,
            }
            match damage_warning(&data) {
                Some(w) => Err(w.into()),
                None => Ok(()),
            }
        }
        LogsCommand::Plot { flight, out } => {
            let store = open(&args.store)?;
            let data = store.read_flight(*flight)?;
            if data.samples.is_empty() {
                bail!("flight {flight} has no samples to plot");
            }
            let title = format!(
                "flight {flight}: {:.2} kJ, {} legs (dotted, numbered)",
                data.meta.totals.unwrap_or_default().energy_kj,
                data.segments.len()
            );
            let svg = power_chart(&title, &data.samples, &data.segments)
                .map_err(|e| anyhow!("drawing the chart: {e}"))?;
            eecpp::render::write_picture(out, &svg)?;
            match damage_warning(&data) {
                Some(w) => Err(w.into()),
                None => Ok(()),
            }
        }
        LogsCommand::Writer { rate, seconds, fsize_limit } => {
            writer(&args.store, *rate, *seconds, *fsize_limit)
        }
        LogsCommand::Open { fsize_limit } => {
            if let Some(limit) = fsize_limit {
                limit_file_size(*limit)?;
            }
            let (store, report) = Store::open(StoreConfig::new(&args.store))?;
            println!("{}", serde_json::json!({"report": report, "flights": store.flights()?}));
            Ok(())
        }
    }
}

/// The crash-test writer: samples at `rate` per second of real time.
fn writer(dir: &std::path::Path, rate: u32, seconds: f64, fsize_limit: Option<u64>) -> Result<()> {
    if let Some(limit) = fsize_limit {
        limit_file_size(limit)?;
    }
    let (store, _) = Store::open(StoreConfig::new(dir))?;
    let mut flight = store.begin_flight(EnergyModel::PAPER, "crash-test writer")?;
    let started = Instant::now();
    println!("started {}", flight.id());
    std::io::stdout().flush()?;
    let period = Duration::from_secs_f64(1.0 / f64::from(rate.max(1)));
    let mut n: u64 = 0;
    let mut errors = 0u64;
    while started.elapsed().as_secs_f64() < seconds {
        let due = period.mul_f64(n as f64);
        let now = started.elapsed();
        if now < due {
            std::thread::sleep(due - now);
            continue;
        }
        let t_us = started.elapsed().as_micros() as u64;
        let phase = n as f64 * 0.01;
        // Channel 4 counts samples (1 mA per sample, modulo 20 A) so a reader can check none is missing.
        let amps = [10.0 + phase.sin(), 10.5 + phase.cos(), 9.5, (n % 20_000) as f64 / 1000.0];
        if let Err(e) = flight.push(SampleRecord::new(t_us, amps, 22.2, 0)) {
            errors += 1;
            if errors == 1 || errors.is_multiple_of(100) {
                eprintln!("write error ({errors}): {e}");
            }
        }
        n += 1;
    }
    let meta = flight.close(&store)?;
    println!("closed {} samples {}", meta.id, meta.totals.map_or(0, |t| t.samples));
    Ok(())
}

#[allow(unsafe_code)]
fn limit_file_size(limit: u64) -> Result<()> {
    let lim = libc::rlimit { rlim_cur: limit as libc::rlim_t, rlim_max: limit as libc::rlim_t };
    // SAFETY: plain libc calls with a valid, initialised struct; ignoring
    // SIGXFSZ makes over-limit writes fail with EFBIG instead of killing us.
    let ok = unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
        libc::setrlimit(libc::RLIMIT_FSIZE, &lim)
    };
    if ok != 0 {
        bail!("setrlimit(RLIMIT_FSIZE) failed: {}", std::io::Error::last_os_error());
    }
    Ok(())
}
