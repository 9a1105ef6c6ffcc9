//! The daemon's start-up steps, in the order `Daemon::start` takes them:
//! the API's certificate, the energy store (and a flight the last daemon
//! left open), the model to start from, the ADC (refusing to start without
//! it when so configured), the MAVLink link and the API's socket.

use super::config::{ClockSource, DaemonConfig};
use super::{api_tls, resume};
use crate::clock::{AutopilotClock, Clock};
use crate::energy::EnergyModel;
use crate::mav::{Link, LinkConfig};
use crate::sense::{MissingAdc, Sampler, SourceMode};
use crate::store::{OpenReport, SegmentRecord, Store, StoreConfig};
use crate::tls_pin::Fingerprint;
use embedded_hal::i2c::I2c;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long a daemon with `source = "ads1115"` waits for the ADC's first scan.
const ADC_START_WAIT: Duration = Duration::from_secs(2);

/// The API's certificate when it is served over TLS (made at first start).
pub fn api_tls(cfg: &DaemonConfig) -> Result<Option<api_tls::ApiTls>, String> {
    if !(cfg.api.enabled && cfg.api_tls()) {
        return Ok(None);
    }
    let (cert, key, ours) = cfg.api_tls_files();
    let tls = api_tls::load_or_make(&cert, &key, ours)?;
    if tls.made {
        tracing::info!(cert = %cert.display(), fingerprint = %tls.fingerprint, "control API: made a self-signed certificate");
    }
    Ok(Some(tls))
}

/// Opens (and repairs) the store; the flight the last daemon left open, if
/// the store kept it open.
pub fn open_store(cfg: &DaemonConfig) -> Result<(Arc<Store>, Option<resume::FlightState>), String> {
    let mut sc = StoreConfig::new(&cfg.store.dir);
    sc.max_flights = (cfg.store.max_flights > 0).then_some(cfg.store.max_flights);
    sc.max_bytes = (cfg.store.max_mib > 0).then_some(cfg.store.max_mib << 20);
    sc.flush_interval = Duration::from_millis(cfg.store.flush_interval_ms);
    // A flight the last daemon left open while the vehicle flew.
    let state_path = resume::path_for(&cfg.store.dir);
    let kept = match resume::FlightState::load(&state_path) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!("{e}");
            None
        }
    };
    sc.keep_open = kept.as_ref().map(|s| s.flight);
    let (store, report) = Store::open(sc)
        .map_err(|e| format!("the energy store {}: {e}", cfg.store.dir.display()))?;
    let resume = kept.filter(|s| report.kept_open == Some(s.flight));
    match &resume {
        Some(s) => tracing::info!(
            flight = s.flight,
            "flight left open by the last daemon: carrying on with it if the vehicle still flies it"
        ),
        None => resume::forget(&state_path),
    }
    log_repairs(&report);
    Ok((Arc::new(store), resume))
}

/// What opening the store found and mended, for the journal.
fn log_repairs(report: &OpenReport) {
    if !report.recovered.is_empty() {
        tracing::warn!("closed interrupted flight(s) {:?} from their samples", report.recovered);
    }
    if report.index_rebuilt {
        tracing::warn!("the store index would not open; rebuilt it from the flight logs");
    }
    for w in &report.warnings {
        tracing::warn!("store: {w}");
    }
    for u in &report.unreadable {
        tracing::warn!(
            "store: {} cannot be read ({}); left untouched, its id is not reused",
            u.file.display(),
            u.reason
        );
    }
    for id in &report.damaged {
        tracing::warn!("store: flight {id} has damaged ranges (read past; intact frames kept)");
    }
    if !report.fits_damaged.is_empty() {
        tracing::warn!(
            "store: fits.log has {} damaged range(s) (read past; intact fits kept)",
            report.fits_damaged.len()
        );
    }
    if !report.torn_kept.is_empty() {
        tracing::warn!(
            "store: cut {} bytes of torn tails, kept in {:?}",
            report.truncated_bytes,
            report.torn_kept
        );
    }
}

/// Segments of the most recent `flights` flights, oldest first.
pub fn recent_segments(store: &Store, flights: usize) -> Vec<(u64, SegmentRecord)> {
    let all = store.flights().unwrap_or_default();
    let mut out = Vec::new();
    for m in all.iter().skip(all.len().saturating_sub(flights.saturating_sub(1))) {
        match store.read_flight(m.id) {
            Ok(d) => out.extend(d.segments.into_iter().map(|s| (m.id, s))),
            Err(e) => tracing::warn!("flight {}: segments not read: {e}", m.id),
        }
    }
    out
}

/// The model to start with: the last adopted fit, or the config's.
/// With `model.resume`, the newer of the last fit the daemon adopted and
/// the last calibration applied (`calibration.json`); else the config's.
pub fn starting_model(cfg: &DaemonConfig, store: &Store) -> (EnergyModel, String) {
    if !cfg.model.resume {
        return (cfg.model(), "config".to_string());
    }
    let mut best: Option<(u64, EnergyModel, String)> = None;
    if let Ok(fits) = store.fits()
        && let Some(f) = fits.iter().rev().find(|f| f.adopted)
        && let Ok(m) = EnergyModel::new(f.lambda_kj_per_m, f.gamma_kj_per_deg)
    {
        best = Some((f.unix_ms, m, format!("last adopted fit ({} legs)", f.segments)));
    }
    let path = crate::calib::applied::path_for(&cfg.store.dir);
    match crate::calib::applied::AppliedCalibration::load(&path) {
        Ok(Some(c)) => {
            if best.as_ref().is_none_or(|b| c.unix_ms > b.0)
                && let Ok(m) = EnergyModel::new(c.lambda_kj_per_m, c.gamma_kj_per_deg)
            {
                best = Some((c.unix_ms, m, format!("calibration of flights {:?}", c.flights)));
            }
        }
        Ok(None) => {}
        Err(e) => tracing::warn!("ignoring the applied calibration: {e}"),
    }
    match best {
        Some((_, m, why)) => (m, why),
        None => (cfg.model(), "config".to_string()),
    }
}

/// Starts the sampler thread unless the autopilot alone is the source. With
/// `source = "ads1115"` the ADC must answer within [`ADC_START_WAIT`]: else
/// the daemon refuses to start (`missing_adc = "refuse"`) or falls back to
/// the autopilot's battery monitor until it does. Returns the mode the
/// sources are then chosen by.
pub async fn start_sampler<I2C, F>(
    cfg: &DaemonConfig,
    open_bus: F,
    clock: Arc<dyn Clock>,
    poll: Duration,
) -> Result<(Option<Sampler>, SourceMode), String>
where
    I2C: I2c + Send + 'static,
    F: FnMut() -> Result<I2C, String> + Send + 'static,
{
    let mode = cfg.sense.source;
    if mode == SourceMode::Autopilot {
        return Ok((None, mode));
    }
    let sampler = Sampler::spawn(open_bus, cfg.sense.clone(), clock, poll)
        .map_err(|e| format!("cannot start the sampler thread: {e}"))?;
    if mode != SourceMode::Ads1115 {
        return Ok((Some(sampler), mode));
    }
    let scanned = || sampler.stats.scans.load(std::sync::atomic::Ordering::Relaxed) > 0;
    let t0 = Instant::now();
    while !scanned() && t0.elapsed() < ADC_START_WAIT {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    if scanned() {
        return Ok((Some(sampler), mode));
    }
    let fault = sampler.stats.report().last_fault.unwrap_or_else(|| "no answer".into());
    let what = format!(
        "sense.source = \"ads1115\" but the ADS1115 at {:#04x} on {} does not answer: {fault}",
        cfg.sense.address, cfg.sense.bus
    );
    match cfg.sense.missing_adc {
        MissingAdc::Refuse => {
            let _ = tokio::task::spawn_blocking(move || sampler.stop()).await;
            Err(format!(
                "{what}; not starting (set sense.missing_adc = \"fallback\" or sense.source = \"auto\" to use the autopilot's battery monitor instead)"
            ))
        }
        MissingAdc::Fallback => {
            tracing::warn!("{what}; using the autopilot's battery monitor until it does");
            Ok((Some(sampler), SourceMode::Auto))
        }
    }
}

/// Starts the MAVLink link as configured.
pub fn start_link(
    cfg: &DaemonConfig,
    autopilot_clock: Option<Arc<crate::clock::AutopilotClock>>,
) -> Result<Link, String> {
    let mut lc = LinkConfig::new(&cfg.link.address);
    lc.heartbeat_timeout = Duration::from_secs_f64(cfg.link.heartbeat_timeout_s);
    lc.component_id = cfg.link.component_id;
    lc.our_battery_id = cfg.gcs.battery_id;
    lc.autopilot_clock = autopilot_clock;
    Link::start(lc).map_err(|m| format!("link.address: {m}"))
}

/// Binds the API's socket (when enabled) and notes its address — and the
/// certificate's fingerprint — in the store's lock file, where `eecpp logs`
/// on the drone finds the daemon that holds the store.
pub async fn bind_api(
    cfg: &DaemonConfig,
    store: &Store,
    fingerprint: Option<&Fingerprint>,
) -> Result<(Option<tokio::net::TcpListener>, Option<SocketAddr>), String> {
    if !cfg.api.enabled {
        return Ok((None, None));
    }
    let l = tokio::net::TcpListener::bind(&cfg.api.bind)
        .await
        .map_err(|e| format!("api.bind {}: {e}", cfg.api.bind))?;
    let addr = l.local_addr().ok();
    if let Some(mut a) = addr {
        if a.ip().is_unspecified() {
            a.set_ip(std::net::Ipv4Addr::LOCALHOST.into());
        }
        let noted = match fingerprint {
            Some(f) => store.note_holder_api(&format!("https://{a}"), Some(&f.to_string())),
            None => store.note_holder_api(&format!("http://{a}"), None),
        };
        if let Err(e) = noted {
            tracing::warn!("cannot note the API's address in the store's lock file: {e}");
        }
    }
    Ok((Some(l), addr))
}

/// The clock the daemon times everything by: the given one, or with
/// `link.clock = "autopilot"` the autopilot's (the link keeps it set).
pub fn daemon_clock(
    source: ClockSource,
    clock: Arc<dyn Clock>,
) -> (Arc<dyn Clock>, Option<Arc<AutopilotClock>>) {
    match source {
        ClockSource::System => (clock, None),
        ClockSource::Autopilot => {
            let c = AutopilotClock::new();
            (c.clone(), Some(c))
        }
    }
}

/// Where the policy starts from: the model, the legs in the fit window and
/// a flight the last daemon left open.
pub struct PolicyStart {
    pub model: EnergyModel,
    pub model_source: String,
    pub history: Vec<(u64, SegmentRecord)>,
    pub resume: Option<resume::FlightState>,
}

/// The model to start from (logged with its source), the legs of earlier
/// flights in the fit window and a flight the last daemon left open.
pub fn policy_start(
    cfg: &DaemonConfig,
    store: &Store,
    resume: Option<resume::FlightState>,
) -> PolicyStart {
    let (model, model_source) = starting_model(cfg, store);
    let history = recent_segments(store, cfg.fit.window_flights);
    tracing::info!(
        "model λ = {} kJ/m, γ = {} kJ/deg ({model_source}); {} legs of earlier flights in the fit window",
        model.lambda_kj_per_m,
        model.gamma_kj_per_deg,
        history.len()
    );
    PolicyStart { model, model_source, history, resume }
}
