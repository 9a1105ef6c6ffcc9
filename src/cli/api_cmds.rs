//! The commands that talk to a running daemon through its control API:
//! `eecpp status`, `replan`, `assign`, and the client a store reader falls
//! back on when the daemon holds the store.

use super::api_client::ApiClient;
use super::api_replies as replies;
use anyhow::Result;
use clap::Args;
use serde_json::Value;

#[derive(Args, Debug)]
pub struct StatusArgs {
    /// The daemon's API.
    #[arg(long, env = "EECPP_API", default_value = "http://127.0.0.1:8787")]
    pub api: String,
    /// Bearer token (when the daemon has one).
    #[arg(long, env = "EECPP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// The SHA-256 fingerprint of the daemon's certificate, over HTTPS
    /// (as `eecpp status` prints it on the drone).
    #[arg(long, env = "EECPP_FINGERPRINT")]
    pub fingerprint: Option<String>,
    /// Print the raw JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args, Debug)]
pub struct AssignArgs {
    /// The drone's assignment file, as `eecpp plan --out` wrote it.
    pub file: std::path::PathBuf,
    #[command(flatten)]
    pub api: StatusArgs,
}

fn client(args: &StatusArgs) -> Result<ApiClient> {
    ApiClient::new(&args.api, args.token.clone(), args.fingerprint.as_deref())
}

pub fn run_status(args: &StatusArgs) -> Result<()> {
    let body = client(args)?.get("/status")?;
    if args.json {
        println!("{body}");
        return Ok(());
    }
    let v: replies::Status = replies::parse("/status", &body)?;
    let (l, e, p, s) = (&v.link, &v.energy, &v.policy, &v.sampler);
    println!("eecpp {} up {:.0} s", v.version, v.uptime_s);
    match &v.api.fingerprint_sha256 {
        Some(f) => println!(
            "  api       TLS · certificate SHA-256 {f}{}",
            if v.api.read_token { " · read-only token set" } else { "" }
        ),
        None => println!("  api       plain HTTP (loopback)"),
    }
    println!(
        "  link      {} · {} · {}",
        l.link,
        if l.armed { "armed" } else { "disarmed" },
        l.mode
    );
    match e.flight {
        Some(f) => println!(
            "  flight    {f}: {:.2} kJ, {:.0} W, {} samples",
            e.flight_kj, e.power_w, e.samples
        ),
        None => println!("  flight    none open"),
    }
    let adc_state = match e.adc.state.as_str() {
        "ok" => "ADC ok".to_string(),
        "off" => "ADC not used".to_string(),
        state => format!(
            "ADC {state} since {:.0} s{}",
            e.adc.since_s,
            e.adc.reason.as_ref().map(|r| format!(": {r}")).unwrap_or_default()
        ),
    };
    println!(
        "  energy    from {} · {adc_state} · {} autopilot battery samples",
        e.source.as_deref().unwrap_or("nothing (no source delivers)"),
        e.autopilot_samples
    );
    println!("  sources   {}", p.autopilot_scale.note);
    println!(
        "  model     λ = {} kJ/m, γ = {} kJ/deg ({})",
        p.model.lambda_kj_per_m, p.model.gamma_kj_per_deg, p.model_source
    );
    if let Some(a) = &p.assignment {
        println!("  cells     {} of {} covered ({a})", p.covered_cells, p.assignment_cells);
    }
    println!("  replans   {}", p.replans.len());
    if let Some(err) = &p.last_replan_error {
        println!("  last replan not made: {err}");
    }
    println!(
        "  sampler   {} scans, {} faults{}",
        s.scans,
        s.faults,
        s.last_fault.as_ref().map(|f| format!(" (last: {f})")).unwrap_or_default()
    );
    if let Some(v) = s.supply_v {
        println!("  supply    {v:.3} V measured ({} supply ADC faults)", s.supply_faults);
    } else if s.supply_faults > 0 {
        println!("  supply    not measured: {} supply ADC faults", s.supply_faults);
    }
    if let Some(z) = &e.zero_error {
        println!("  zero      {z}");
    }
    Ok(())
}

pub fn run_replan(args: &StatusArgs) -> Result<()> {
    let body = client(args)?.post("/replan")?;
    if args.json {
        println!("{body}");
        return Ok(());
    }
    let r: replies::Replan = replies::parse("/replan", &body)?;
    println!(
        "replanned: {} cells from item {} in {:.1} ms; {:.1} kJ to finish",
        r.cells, r.anchor_seq, r.plan_ms, r.predicted_kj
    );
    Ok(())
}

pub fn run_assign(args: &AssignArgs) -> Result<()> {
    let text = eecpp::limited::read_text(&args.file, eecpp::limited::PLAN_BYTES)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", args.file.display()))?;
    // Checked here first, so a bad file is named before anything is sent.
    let name = args.file.display().to_string();
    eecpp::plan::Assignment::parse(&name, &text)?;
    let body: Value =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{name}: not JSON: {e}"))?;
    let reply = client(&args.api)?.post_json("/assignment", &body)?;
    if args.api.json {
        println!("{reply}");
        return Ok(());
    }
    let v: replies::Assign = replies::parse("/assignment", &reply)?;
    println!("drone {} now covers {} cells of {} (kept at {})", v.drone, v.cells, v.source, v.path);
    if let Some(r) = &v.replan {
        println!("replanned in flight: {} cells, {:.1} kJ to finish", r.cells, r.predicted_kj);
    }
    if let Some(e) = &v.replan_error {
        println!("not replanned: {e}");
    }
    Ok(())
}

/// The API client a store reader falls back on when the daemon holds the
/// store: the API that daemon recorded in the store (else `EECPP_API`, else
/// the default address), its certificate pinned as recorded there.
pub fn fallback_client(store: &std::path::Path) -> Result<ApiClient> {
    let base = eecpp::store::Store::holder_api(store)
        .or_else(|| std::env::var("EECPP_API").ok())
        .unwrap_or_else(|| "http://127.0.0.1:8787".into());
    let pin = eecpp::store::Store::holder_fingerprint(store);
    ApiClient::new(&base, std::env::var("EECPP_TOKEN").ok(), pin.as_deref())
}
