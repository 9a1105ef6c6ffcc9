//! `eecpp daemon` (the onboard service), `eecpp simulate` (the whole system
//! against the simulated drone) and `eecpp status` / `eecpp replan` (ask a
//! running daemon through its API).

use super::runtime;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use eecpp::daemon::{Daemon, DaemonConfig, watchdog};
use eecpp::energy::EnergyModel;
use eecpp::mission::{MissionEnd, MissionSettings};
use eecpp::sim::TruthModel;
use eecpp::simulate::{SimulationOptions, SimulationReport, run as simulate};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct DaemonArgs {
    /// The configuration file (see config/eecpp.toml).
    #[arg(long, default_value = "/etc/eecpp/eecpp.toml")]
    pub config: PathBuf,
    /// Check the configuration and exit.
    #[arg(long)]
    pub check: bool,
    /// Use this store directory instead of the config's `store.dir`.
    #[arg(long)]
    pub store: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Daemon configuration (default: built-in defaults with a temporary store).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The area to survey.
    #[arg(long, default_value = "config/examples/area4.txt")]
    pub map: PathBuf,
    #[arg(long, default_value_t = 10.0)]
    pub cell_m: f64,
    /// Launch cell ROW,COL (default: the map's S).
    #[arg(long)]
    pub start: Option<String>,
    /// Simulated seconds per real second.
    #[arg(long, default_value_t = 25.0)]
    pub time_scale: f64,
    /// The simulated drone's true λ (kJ/m) and γ (kJ/deg), which the daemon must find.
    #[arg(long, default_value_t = 0.10)]
    pub truth_lambda: f64,
    #[arg(long, default_value_t = 0.02)]
    pub truth_gamma: f64,
    /// Relative noise of each leg's energy.
    #[arg(long, default_value_t = 0.03)]
    pub leg_noise: f64,
    /// Energy store directory (default: a fresh temporary one).
    #[arg(long)]
    pub store: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop the daemon this many simulated seconds after take-off.
    #[arg(long)]
    pub stop_after: Option<f64>,
    /// Unplug the simulated ADC from FROM to TO simulated seconds after take-off
    /// (e.g. 60,90): the daemon carries on from the autopilot's battery monitor.
    #[arg(long, value_name = "FROM,TO")]
    pub adc_outage: Option<String>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_outage(s: &str) -> Result<(f64, f64)> {
    let (a, b) = s.split_once(',').ok_or_else(|| {
        anyhow!("--adc-outage {s}: give FROM,TO in seconds after take-off, e.g. 60,90")
    })?;
    let (a, b): (f64, f64) = (
        a.trim().parse().map_err(|_| anyhow!("--adc-outage: '{a}' is not a number of seconds"))?,
        b.trim().parse().map_err(|_| anyhow!("--adc-outage: '{b}' is not a number of seconds"))?,
    );
    if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b) {
        bail!("--adc-outage {s}: use 0 ≤ FROM < TO");
    }
    Ok((a, b))
}

/// Resolves on SIGTERM or SIGINT.
async fn terminated() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) {
            (Ok(mut term), Ok(mut int)) => tokio::select! {
                _ = term.recv() => "SIGTERM",
                _ = int.recv() => "SIGINT",
            },
            _ => {
                let _ = tokio::signal::ctrl_c().await;
                "interrupt"
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "interrupt"
    }
}

#[cfg(feature = "rpi")]
fn bus_opener(path: String) -> impl FnMut() -> Result<rppal::i2c::I2c, String> + Send + 'static {
    move || eecpp::sense::open_bus(&path)
}

#[cfg(not(feature = "rpi"))]
fn bus_opener(
    path: String,
) -> impl FnMut() -> Result<eecpp::sense::SimAds1115, String> + Send + 'static {
    move || {
        Err(format!(
            "this build has no I²C backend for {path}: build with `--features rpi` on the Raspberry Pi"
        ))
    }
}

pub fn run_daemon(args: &DaemonArgs) -> Result<()> {
    let mut cfg = DaemonConfig::load(&args.config)?;
    if let Some(s) = &args.store {
        cfg.store.dir = s.clone();
    }
    if args.check {
        println!("{}: ok", args.config.display());
        return Ok(());
    }
    runtime()?.block_on(async {
        let clock = eecpp::clock::MonotonicClock::new();
        let mut daemon = Daemon::start(
            cfg.clone(),
            bus_opener(cfg.sense.bus.clone()),
            clock,
            Duration::from_micros(200),
        )
        .await
        .map_err(|m| anyhow!(m))?;
        let api = daemon.api_addr.map(|a| format!(", API on http://{a}")).unwrap_or_default();
        tracing::info!(
            "eecpp {} running: link {}{api}",
            env!("CARGO_PKG_VERSION"),
            cfg.link.address
        );
        watchdog::ready(&format!("logging energy; link {}{api}", cfg.link.address));
        let failed = tokio::select! {
            why = terminated() => {
                tracing::info!("{why}: stopping");
                None
            }
            what = daemon.failure() => {
                tracing::error!("{what}: stopping so that systemd restarts the service");
                Some(what)
            }
        };
        watchdog::stopping();
        if let Some(m) = daemon.shutdown().await {
            tracing::info!(
                "flight {} closed at shutdown: {:.2} kJ",
                m.id,
                m.totals.map_or(0.0, |t| t.energy_kj)
            );
        }
        match failed {
            Some(what) => Err(anyhow!(what)),
            None => Ok(()),
        }
    })
}

pub fn run_simulate(args: &SimulateArgs) -> Result<()> {
    if !(args.time_scale > 0.0 && args.time_scale <= 200.0) {
        bail!("--time-scale {} is not valid: use 0 < scale ≤ 200", args.time_scale);
    }
    let truth = EnergyModel::new(args.truth_lambda, args.truth_gamma)
        .context("--truth-lambda/--truth-gamma")?;
    if !(0.0..0.5).contains(&args.leg_noise) {
        bail!("--leg-noise {} is not valid: use 0 ≤ noise < 0.5", args.leg_noise);
    }
    let mut cfg = match &args.config {
        Some(p) => DaemonConfig::load(p)?,
        None => {
            let mut c = DaemonConfig::default();
            c.sense.sensor = "acs712-30a".into();
            c
        }
    };
    let temp = std::env::temp_dir().join(format!("eecpp-simulate-{}", std::process::id()));
    let keep = args.store.is_some();
    let store = args.store.clone().unwrap_or_else(|| temp.join("store"));
    cfg.store.dir = store.clone();
    let opts = SimulationOptions {
        map: args.map.clone(),
        cell_m: args.cell_m,
        start: args.start.clone(),
        settings: MissionSettings { alt_m: 30.0, speed_m_s: 5.0, end: MissionEnd::Rtl },
        truth: TruthModel {
            lambda_kj_per_m: truth.lambda_kj_per_m,
            gamma_kj_per_deg: truth.gamma_kj_per_deg,
            leg_noise: args.leg_noise,
            idle_w: 0.0,
        },
        time_scale: args.time_scale,
        config: cfg,
        work_dir: store.parent().map(|p| p.to_path_buf()).unwrap_or_else(|| temp.clone()),
        seed: args.seed,
        timeout: Duration::from_secs(600),
        stop_after_s: args.stop_after,
        cancel: None,
        adc_outage: args.adc_outage.as_deref().map(parse_outage).transpose()?,
        battery_monitor: eecpp::sim::BatteryMonitor::default(),
    };
    let report = runtime()?.block_on(async move {
        let (tx, rx) = tokio::sync::watch::channel(false);
        let opts = SimulationOptions { cancel: Some(rx), ..opts };
        let run = simulate(opts);
        tokio::pin!(run);
        tokio::select! {
            r = &mut run => r,
            why = terminated() => {
                tracing::warn!("{why}: stopping the daemon mid-flight");
                tx.send_replace(true);
                run.await
            }
        }
    });
    if !keep {
        // Without --store the flight's store is scratch: removed whether it flew or failed.
        let _ = std::fs::remove_dir_all(&temp);
    }
    let report = report.map_err(|m| anyhow!(m))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report, &store, keep);
    }
    Ok(())
}

/// The simulation's story: the models (start, truth, fitted, in use), the
/// replans, what the flight logged and covered, and what the ground saw.
fn print_report(r: &SimulationReport, store: &std::path::Path, keep: bool) {
    println!(
        "simulated flight over {} ({} cells) at {}× time: {:.0} s simulated in {:.1} s",
        r.area,
        r.cells,
        (r.sim_seconds / r.real_seconds.max(1e-9)).round(),
        r.sim_seconds,
        r.real_seconds
    );
    println!(
        "  start model   λ = {:.4} kJ/m, γ = {:.5} kJ/deg (ground plan {:.1} kJ)",
        r.start_model.lambda_kj_per_m, r.start_model.gamma_kj_per_deg, r.ground_plan_kj
    );
    print_models(r);
    print_replans(&r.policy);
    print_flight(r);
    print_checks(r);
    if keep {
        println!(
            "  store         {} (eecpp logs --store {} list)",
            store.display(),
            store.display()
        );
    }
}

/// The truth, the fit and the model in use.
fn print_models(r: &SimulationReport) {
    let p = &r.policy;
    println!("  truth         λ = {:.4} kJ/m, γ = {:.5} kJ/deg", r.truth.0, r.truth.1);
    match &p.last_fit {
        Some(f) => println!(
            "  fitted        λ = {:.4} ± {:.4} kJ/m ({:+.1} %), γ = {:.5} ± {:.5} kJ/deg ({:+.1} %) from {} legs ({} outliers)",
            f.fit.lambda_kj_per_m,
            f.fit.lambda_ci95,
            (f.fit.lambda_kj_per_m / r.truth.0 - 1.0) * 100.0,
            f.fit.gamma_kj_per_deg,
            f.fit.gamma_ci95,
            (f.fit.gamma_kj_per_deg / r.truth.1 - 1.0) * 100.0,
            f.fit.used,
            f.fit.outliers.len()
        ),
        None => println!("  fitted        (no fit)"),
    }
    println!(
        "  model in use  λ = {:.4}, γ = {:.5} ({}; {} fits, {} adopted)",
        p.model.lambda_kj_per_m, p.model.gamma_kj_per_deg, p.model_source, p.fits, p.adopted_fits
    );
}

/// Each replan, and why the last one was not made.
fn print_replans(p: &eecpp::daemon::PolicyStatus) {
    for (k, rp) in p.replans.iter().enumerate() {
        println!(
            "  replan {}      {} at item {}: {} cells left, planned in {:.1} ms, {} items uploaded in {:.0} ms, predicted {:.1} kJ to finish",
            k + 1,
            rp.trigger,
            rp.anchor_seq,
            rp.cells,
            rp.plan_ms,
            rp.items,
            rp.upload_ms,
            rp.predicted_kj
        );
    }
    if let Some(e) = &p.last_replan_error {
        println!("  last replan   not made: {e}");
    }
}

/// The flight's prediction, coverage, logged energy against the truth, both sources and gaps.
fn print_flight(r: &SimulationReport) {
    let p = &r.policy;
    if let Some(f) = &p.last_flight {
        if let (Some(pr), Some(lg), Some(err)) =
            (f.predicted_remainder_kj, f.logged_remainder_kj, f.prediction_error)
        {
            println!(
                "  prediction    {pr:.1} kJ predicted for the rest of the flight, {lg:.1} kJ logged ({:+.1} %)",
                err * 100.0
            );
        }
        println!(
            "  coverage      {} of {} cells covered{}",
            f.covered_cells,
            r.cells,
            if f.dropped_cells.is_empty() {
                String::new()
            } else {
                format!(", {} dropped for the energy reserve", f.dropped_cells.len())
            }
        );
    }
    println!(
        "  energy        {:.1} kJ logged from {} samples ({:.0} per simulated s); truth {:.1} kJ ({:+.1} %)",
        r.logged_kj,
        r.samples,
        r.scans_per_sim_s,
        r.truth_kj,
        (r.logged_kj / r.truth_kj.max(1e-9) - 1.0) * 100.0
    );
    if let Some(m) = &r.flight_meta {
        let ap = match (m.autopilot_totals, m.comparison) {
            (Some(a), Some(c)) => format!(
                "the autopilot's battery monitor {:.1} kJ, {:+.1} % against the ADC over {:.0} s",
                a.energy_kj,
                (c.ratio().unwrap_or(1.0) - 1.0) * 100.0,
                c.overlap_s
            ),
            (Some(a), None) => format!("the autopilot's battery monitor {:.1} kJ", a.energy_kj),
            _ => "no autopilot battery samples".into(),
        };
        println!("  sources       {ap}");
    }
    for g in &r.flight_gaps {
        println!("  gap           at {:.1} s: {}", g.t_us as f64 / 1e6, g.reason);
    }
}

/// The reserve, what the ground station heard, the final mission's check.
fn print_checks(r: &SimulationReport) {
    let p = &r.policy;
    if let Some(res) = &p.reserve {
        println!(
            "  reserve       {:.1} kJ left, {:.1} kJ needed + {:.1} kJ margin: {}",
            res.check.left_kj,
            res.check.predicted_kj,
            res.check.reserve_kj,
            if res.check.ok { "ok" } else { "short" }
        );
    }
    println!(
        "  ground station saw {} NAMED_VALUE_FLOAT and {} BATTERY_STATUS (id {}) from us",
        r.gcs_named_values, r.gcs_battery_status, 7
    );
    if let Some(c) = &r.final_mission_check {
        println!("  final mission {} items, re-checked: {c}", r.final_mission_items);
    }
}
