//! `eecpp calibrate plan|fly|fit|report`: calibration flights end to end.

use super::api_client::ApiClient;
use super::choices::EndArg;
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use eecpp::area::LatLon;
use eecpp::calib::applied::{AppliedCalibration, path_for};
use eecpp::calib::{self, CalibFit, CalibSettings, LegTable};
use eecpp::mission::{read_qgc_plan, write_qgc_plan};
use eecpp::store::{SegmentRecord, Store, StoreConfig, StoreError};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(subcommand)]
    pub command: CalibrateCommand,
}

#[derive(Subcommand, Debug)]
pub enum CalibrateCommand {
    /// Write the calibration patterns as a mission (and its leg table, <out>.legs.json).
    Plan(PlanArgs),
    /// Upload the calibration mission through the running daemon, which tags the legs.
    Fly(FlyArgs),
    /// Fit λ and γ from the tagged legs of calibration flights.
    Fit(FitArgs),
    /// Draw the paper's Fig. 2 for this airframe (SVG, or PNG when --out ends in .png).
    Report(ReportArgs),
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Launch point LAT,LON.
    #[arg(long, allow_hyphen_values = true)]
    pub home: String,
    /// Repetitions of every pattern (fly the plan again to add more: `fit` uses every flight).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Cruise speed, m/s.
    #[arg(long, default_value_t = 5.0)]
    pub speed: f64,
    /// Altitude above home, m.
    #[arg(long, default_value_t = 10.0)]
    pub alt: f64,
    /// Half-width of the square box around home the flight stays in, m.
    #[arg(long = "box", default_value_t = 50.0)]
    pub box_m: f64,
    /// Hover before each pattern, s.
    #[arg(long, default_value_t = 3.0)]
    pub pause: f64,
    #[arg(long, value_enum, default_value_t = EndArg::Rtl)]
    pub end: EndArg,
    /// The mission (QGC .plan); the leg table goes next to it.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
pub struct FlyArgs {
    /// The mission `calibrate plan` wrote (its .legs.json is read too).
    #[arg(long)]
    pub plan: PathBuf,
    /// Also arm, switch to AUTO and start (otherwise the pilot does).
    #[arg(long)]
    pub start: bool,
    #[arg(long, env = "EECPP_API", default_value = "http://127.0.0.1:8787")]
    pub api: String,
    #[arg(long, env = "EECPP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
}

#[derive(Args, Debug)]
pub struct SourceArgs {
    /// The energy store (read through the daemon's API while it runs).
    #[arg(long, env = "EECPP_STORE", default_value = "/var/lib/eecpp/store")]
    pub store: PathBuf,
    /// Flights to use (comma-separated ids; default: every flight with calibration legs).
    #[arg(long, value_delimiter = ',')]
    pub flights: Vec<u64>,
    /// Repetitions every pattern should have.
    #[arg(long, default_value_t = 3)]
    pub min_reps: usize,
}

#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// Write the model for the daemon (calibration.json next to the store).
    #[arg(long)]
    pub apply: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: &CalibrateArgs) -> Result<()> {
    match &args.command {
        CalibrateCommand::Plan(a) => run_plan(a),
        CalibrateCommand::Fly(a) => run_fly(a),
        CalibrateCommand::Fit(a) => run_fit(a),
        CalibrateCommand::Report(a) => run_report(a),
    }
}

/// `calib.plan` → `calib.legs.json`.
pub fn legs_path(plan: &Path) -> PathBuf {
    plan.with_extension("legs.json")
}

fn run_plan(a: &PlanArgs) -> Result<()> {
    let home = LatLon::parse(&a.home).map_err(|m| anyhow!("--home: {m}"))?;
    let s = CalibSettings {
        home,
        repeats: a.repeats,
        speed_m_s: a.speed,
        alt_m: a.alt,
        box_m: a.box_m,
        pause_s: a.pause,
        end: a.end.into(),
    };
    let p = calib::plan_calibration(&s).map_err(|m| anyhow!(m))?;
    let text = serde_json::to_string_pretty(&write_qgc_plan(&p.mission))?;
    std::fs::write(&a.out, text).with_context(|| format!("writing {}", a.out.display()))?;
    let legs = legs_path(&a.out);
    std::fs::write(&legs, serde_json::to_string_pretty(&p.table)?)
        .with_context(|| format!("writing {}", legs.display()))?;
    let pattern_legs = p.table.legs.iter().filter(|l| l.tag.starts_with("cal:")).count();
    let minutes =
        p.length_m / a.speed / 60.0 + (a.repeats * p.table.patterns.len()) as f64 * a.pause / 60.0;
    println!(
        "{}: {} items, {} patterns × {} repetitions ({pattern_legs} pattern legs), inside ±{} m of home at {} m; {:.0} m, about {:.0} min of flight",
        a.out.display(),
        p.mission.items.len(),
        p.table.patterns.len(),
        a.repeats,
        a.box_m,
        a.alt,
        p.length_m,
        minutes.ceil()
    );
    let mut pts = vec![(0.0, 0.0)];
    pts.extend(p.local.iter().copied());
    pts.push((0.0, 0.0));
    let turns: f64 = pts
        .windows(3)
        .filter(|w| {
            (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) > 0.5
                && (w[2].0 - w[1].0).hypot(w[2].1 - w[1].1) > 0.5
        })
        .map(|w| eecpp::energy::exterior_angle_deg(w[0], w[1], w[2]))
        .sum();
    let model = eecpp::energy::EnergyModel::PAPER;
    let kj = model.distance_kj(p.length_m + 2.0 * a.alt) + model.turn_kj(turns);
    println!(
        "energy by the paper's model: about {kj:.0} kJ ({:.0} Wh) plus hover; check it against your battery (the daemon's reserve check will return home early if it does not fit)",
        kj / 3.6
    );
    println!("{}: which leg is which (needed by `calibrate fly`)", legs.display());
    Ok(())
}

/// Reads a calibration mission and its leg table and checks them together.
pub fn read_plan(plan: &Path) -> Result<(serde_json::Value, LegTable)> {
    let text = eecpp::limited::read_text(plan, eecpp::limited::PLAN_BYTES)
        .with_context(|| format!("reading {}", plan.display()))?;
    let mission = read_qgc_plan(&text).map_err(|e| anyhow!("{}: {e}", plan.display()))?;
    let legs = legs_path(plan);
    let ltext =
        eecpp::limited::read_text(&legs, eecpp::limited::PLAN_BYTES).with_context(|| {
            format!("reading {} (written by `calibrate plan` next to the mission)", legs.display())
        })?;
    let table: LegTable =
        serde_json::from_str(&ltext).map_err(|e| anyhow!("{}: {e}", legs.display()))?;
    calib::check(&mission, &table)
        .map_err(|m| anyhow!("{} with {}: {m}", plan.display(), legs.display()))?;
    let value: serde_json::Value = serde_json::from_str(&text)?;
    Ok((value, table))
}

fn run_fly(a: &FlyArgs) -> Result<()> {
    let (plan, legs) = read_plan(&a.plan)?;
    let api = ApiClient::new(&a.api, a.token.clone(), None)?;
    let body = serde_json::json!({ "plan": plan, "legs": legs, "start": a.start });
    let reply = api.post_json("/calibration", &body)?;
    let v: super::api_replies::Calibration = super::api_replies::parse("/calibration", &reply)?;
    println!(
        "{} items uploaded, {} pattern legs will be tagged: {}",
        v.items, v.pattern_legs, v.note
    );
    println!("after landing: eecpp calibrate fit (add --apply to use the result)");
    Ok(())
}

/// The legs of the chosen flights, from the store or through the API.
fn load_flights(src: &SourceArgs) -> Result<Vec<(u64, Vec<SegmentRecord>)>> {
    let has_cal = |segs: &[SegmentRecord]| {
        segs.iter().any(|s| s.tag.as_deref().is_some_and(|t| t.starts_with("cal:")))
    };
    match Store::open(StoreConfig::new(&src.store)) {
        Ok((store, _)) => {
            let mut out = Vec::new();
            for m in store.flights()? {
                if !src.flights.is_empty() && !src.flights.contains(&m.id) {
                    continue;
                }
                let d = store.read_flight(m.id)?;
                if has_cal(&d.segments) || src.flights.contains(&m.id) {
                    out.push((m.id, d.segments));
                }
            }
            Ok(out)
        }
        Err(StoreError::Busy { .. }) => {
            let api = super::api_cmds::fallback_client(&src.store)?;
            eprintln!(
                "note: the daemon holds {}; asking its API at {}",
                src.store.display(),
                api.base()
            );
            let flights: Vec<serde_json::Value> = serde_json::from_str(&api.get("/flights")?)?;
            let mut out = Vec::new();
            for f in flights {
                let Some(id) = f["id"].as_u64() else { continue };
                if !src.flights.is_empty() && !src.flights.contains(&id) {
                    continue;
                }
                let csv = api.get(&format!("/flights/{id}/segments.csv"))?;
                let segs: Vec<SegmentRecord> = eecpp::store::export::read_segments_csv(&csv)
                    .map_err(|e| anyhow!("{}/flights/{id}/segments.csv: {e}", api.base()))?;
                if has_cal(&segs) || src.flights.contains(&id) {
                    out.push((id, segs));
                }
            }
            Ok(out)
        }
        Err(e) => Err(anyhow!("{}: {e}", src.store.display())),
    }
}

fn fit_from(src: &SourceArgs) -> Result<(CalibFit, Vec<u64>)> {
    let flights = load_flights(src)?;
    if flights.is_empty() {
        bail!(
            "no flight in {} has calibration legs (fly one with `eecpp calibrate fly`, or name flights with --flights)",
            src.store.display()
        );
    }
    let ids: Vec<u64> = flights.iter().map(|f| f.0).collect();
    let f = calib::fit_calibration(&flights, &calib::standard(), src.min_reps)
        .map_err(|m| anyhow!(m))?;
    Ok((f, ids))
}

fn run_fit(a: &FitArgs) -> Result<()> {
    let (f, ids) = fit_from(&a.source)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&f)?);
    } else {
        print_fit(&f, &ids);
    }
    if a.apply {
        f.applicable().map_err(|m| anyhow!(m))?;
        let c = AppliedCalibration {
            lambda_kj_per_m: f.lambda.value,
            gamma_kj_per_deg: f.gamma.value,
            lambda_ci95: f.lambda.ci95,
            gamma_ci95: f.gamma.ci95,
            unix_ms: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_millis() as u64),
            flights: ids,
        };
        let path = path_for(&a.source.store);
        c.save(&path).map_err(|m| anyhow!("{m} (run as the daemon's user: sudo -u eecpp …)"))?;
        println!(
            "applied: {} (the daemon starts from it; restart it: systemctl restart eecpp)",
            path.display()
        );
    } else if f.applicable().is_err() {
        eprintln!("warning: this fit cannot be applied: {}", f.applicable().unwrap_err());
    }
    Ok(())
}

fn print_fit(f: &CalibFit, ids: &[u64]) {
    println!("calibration from flight(s) {ids:?}: {} repetitions", f.instances.len());
    println!("  pattern       n   energy kJ (mean ± sd)   distance m   speed m/s");
    for s in &f.patterns {
        println!(
            "  {:<10} {:>4}   {:>8.3} ± {:<8.3}      {:>7.1}      {:>5.2}{}{}",
            s.pattern.name,
            s.n,
            s.mean_kj,
            s.std_kj,
            s.mean_distance_m,
            s.mean_speed_m_s,
            if s.pattern.name == "turn-180" { "   (shown, not fitted)" } else { "" },
            if s.too_few { "   ← too few" } else { "" }
        );
    }
    println!(
        "  λ = {:.4} kJ/m  (se {:.4}, 95 % ± {:.4}, R² {:.3}, {} straight lines)",
        f.lambda.value, f.lambda.se, f.lambda.ci95, f.lambda.r2, f.lambda.n
    );
    println!(
        "  γ = {:.5} kJ/deg (se {:.5}, 95 % ± {:.5}, R² {:.3}, {} turns; straight reference {:.4} kJ/m)",
        f.gamma.value, f.gamma.se, f.gamma.ci95, f.gamma.r2, f.gamma.n, f.straight_kj_per_m
    );
    if let Some(j) = &f.joint {
        println!(
            "  joint fit of every pattern leg: λ = {:.4} ± {:.4}, γ = {:.5} ± {:.5} ({} legs)",
            j.lambda_kj_per_m, j.lambda_ci95, j.gamma_kj_per_deg, j.gamma_ci95, j.used
        );
    }
    for w in &f.warnings {
        println!("  note: {w}");
    }
}

/// "Calibration of λ and γ — flight 3, 14 repetitions" (flights 1–3, 5 …).
fn report_title(f: &CalibFit, ids: &[u64]) -> String {
    let list: Vec<String> = ids.iter().map(u64::to_string).collect();
    let flights = match list.len() {
        1 => format!("flight {}", list[0]),
        _ => format!("flights {}", list.join(", ")),
    };
    format!("Calibration of λ and γ — {flights}, {} repetitions", f.instances.len())
}

fn run_report(a: &ReportArgs) -> Result<()> {
    let (f, ids) = fit_from(&a.source)?;
    let svg = calib::report_svg(&f, &report_title(&f, &ids)).map_err(|m| anyhow!(m))?;
    eecpp::render::write_picture(&a.out, &svg)?;
    println!("{}", a.out.display());
    Ok(())
}
