//! `eecpp sim` (run the simulated autopilot) and `eecpp mav` (talk to an
//! autopilot: status, mission upload/download, fly a mission).

use super::runtime;
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use eecpp::area::LatLon;
use eecpp::mav::command::CommandConfig;
use eecpp::mav::mission::{TransferConfig, download, upload, upload_mission};
use eecpp::mav::{Autopilot, Link, LinkConfig};
use eecpp::mission::{Mission, read_qgc_plan, read_wpl};
use eecpp::sim::{SimAutopilot, SimConfig};
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Loopback TCP port (ArduPilot SITL uses 5760); repeat for more ports
    /// onto the same vehicle, one client each (e.g. a ground station on
    /// 5760 and the daemon on 5762), messages between clients routed as
    /// ArduPilot routes them.
    #[arg(long, default_values_t = [5760])]
    pub port: Vec<u16>,
    /// Simulated seconds per real second.
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// Behave like PX4 instead of ArduCopter.
    #[arg(long)]
    pub px4: bool,
    /// Probability of losing each packet.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Home position.
    #[arg(long, default_value = "43.0008,-78.7890", allow_hyphen_values = true)]
    pub home: String,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    pub seconds: Option<f64>,
}

#[derive(Args, Debug)]
pub struct MavArgs {
    /// Connection: serial:/dev/serial0:921600, udpin:0.0.0.0:14540, tcpout:127.0.0.1:5760, …
    #[arg(long, default_value = "tcpout:127.0.0.1:5760")]
    pub connect: String,
    #[command(subcommand)]
    pub command: MavCommand,
}

#[derive(Subcommand, Debug)]
pub enum MavCommand {
    /// Print the link state and telemetry once a second.
    Status {
        #[arg(long, default_value_t = 5)]
        seconds: u64,
    },
    /// Upload a mission (.plan or .waypoints).
    Upload { mission: PathBuf },
    /// Download the vehicle's mission as a .plan file.
    Download {
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Upload, wait for a position, arm (in GUIDED), AUTO, start; report each item until it lands.
    /// Exits non-zero when the start fails (the motors are disarmed again), the autopilot
    /// reboots or the link drops during the flight, or it lands before the last item.
    Fly { mission: PathBuf },
}

pub fn run_sim(args: &SimArgs) -> Result<()> {
    let home = LatLon::parse(&args.home).map_err(|m| anyhow!("--home: {m}"))?;
    if !(args.time_scale > 0.0 && args.time_scale <= 1000.0) {
        bail!("--time-scale {} is not valid: use 0 < scale ≤ 1000", args.time_scale);
    }
    if !(0.0..1.0).contains(&args.loss) {
        bail!("--loss {} is not valid: use 0 ≤ loss < 1", args.loss);
    }
    let cfg = SimConfig {
        flavour: if args.px4 { Autopilot::Px4 } else { Autopilot::ArduPilot },
        home,
        time_scale: args.time_scale,
        loss: args.loss,
        port: args.port[0],
        ..SimConfig::default()
    };
    let mut seen = std::collections::HashSet::new();
    if let Some(p) = args.port.iter().find(|p| !seen.insert(**p)) {
        bail!("--port {p} is given twice: each port takes one client of its own");
    }
    runtime()?.block_on(async {
        let sim = SimAutopilot::start(cfg)
            .await
            .with_context(|| format!("listening on 127.0.0.1:{}", args.port[0]))?;
        let mut addresses = vec![sim.address()];
        for &p in &args.port[1..] {
            let a =
                sim.add_port_at(p).await.with_context(|| format!("listening on 127.0.0.1:{p}"))?;
            addresses.push(a);
        }
        println!(
            "simulated {} listening: connect with {}",
            if args.px4 { "PX4" } else { "ArduCopter" },
            addresses.join(" or ")
        );
        match args.seconds {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s)).await,
            None => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        println!("ground-truth energy used: {:.2} kJ", sim.energy_kj());
        Ok(())
    })
}

fn load_mission(path: &Path) -> Result<Mission> {
    let text = eecpp::limited::read_text(path, eecpp::limited::PLAN_BYTES)
        .with_context(|| format!("reading {}", path.display()))?;
    let m = if path.extension().is_some_and(|e| e == "plan") {
        read_qgc_plan(&text)
    } else {
        read_wpl(&text)
    };
    m.map_err(|e| anyhow!("{}: {e}", path.display()))
}

async fn up(link: &Link) -> Result<()> {
    link.wait_up(Duration::from_secs(15)).await.map(|_| ()).ok_or_else(|| {
        let t = link.telemetry().borrow().clone();
        anyhow!(
            "no autopilot heartbeat within 15 s (link {:?}{})",
            t.link,
            t.status_text.map(|s| format!(": {s}")).unwrap_or_default()
        )
    })
}

fn command_name(c: u16) -> &'static str {
    use eecpp::mission::cmd;
    match c {
        cmd::NAV_WAYPOINT => "waypoint",
        cmd::NAV_TAKEOFF => "take-off",
        cmd::NAV_LAND => "land",
        cmd::NAV_RETURN_TO_LAUNCH => "return to launch",
        _ => "navigation item",
    }
}

pub fn run_mav(args: &MavArgs) -> Result<()> {
    runtime()?.block_on(async {
        let link =
            Link::start(LinkConfig::new(&args.connect)).map_err(|m| anyhow!("--connect: {m}"))?;
        up(&link).await?;
        let target = link.target().ok_or_else(|| anyhow!("no autopilot"))?;
        eprintln!("connected to system {} ({:?})", target.system, target.autopilot);
        let tcfg = TransferConfig::default();
        let ccfg = CommandConfig::default();
        match &args.command {
            MavCommand::Status { seconds } => {
                for _ in 0..*seconds {
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    let t = link.telemetry().borrow().clone();
                    println!("{}", serde_json::to_string(&t)?);
                }
            }
            MavCommand::Upload { mission } => {
                let m = load_mission(mission)?;
                let r = upload_mission(&link, &m, &tcfg).await?;
                println!("uploaded {} items ({} retries)", r.items, r.retries);
            }
            MavCommand::Download { out } => {
                download_to(&link, target.autopilot, out.as_deref(), &tcfg).await?
            }
            MavCommand::Fly { mission } => {
                fly(&link, target.autopilot, mission, &tcfg, &ccfg).await?
            }
        }
        link.shutdown();
        Ok(())
    })
}

/// Downloads the vehicle's mission as a QGroundControl plan (to `out`, or stdout).
async fn download_to(
    link: &Link,
    autopilot: Autopilot,
    out: Option<&std::path::Path>,
    tcfg: &TransferConfig,
) -> Result<()> {
    let (items, _) = download(link, tcfg).await?;
    let skip = usize::from(autopilot == Autopilot::ArduPilot && !items.is_empty());
    let home = items
        .first()
        .map(|h| LatLon { lat: h.lat, lon: h.lon })
        .unwrap_or(LatLon { lat: 0.0, lon: 0.0 });
    // ArduPilot's item 0 is home, its altitude AMSL.
    let home_alt_m = if skip == 1 { items[0].alt } else { 0.0 };
    let (firmware, default_speed) = match autopilot {
        // The firmware's own defaults when the mission sets no
        // speed: ArduCopter WPNAV_SPEED 10 m/s, PX4 MPC_XY_CRUISE 5 m/s.
        Autopilot::Px4 => (eecpp::mission::FIRMWARE_PX4, 5.0),
        _ => (eecpp::mission::FIRMWARE_ARDUPILOT, 10.0),
    };
    let speed_m_s = Mission::speed_from_items(&items).unwrap_or(default_speed);
    let m = Mission { home, home_alt_m, items: items[skip..].to_vec(), speed_m_s };
    let text = serde_json::to_string_pretty(&eecpp::mission::write_qgc_plan_for(&m, firmware))?;
    match out {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => println!("{text}"),
    }
    Ok(())
}

/// Uploads a mission, arms, starts it and follows the flight to the landing.
async fn fly(
    link: &Link,
    autopilot: Autopilot,
    mission: &std::path::Path,
    tcfg: &TransferConfig,
    ccfg: &CommandConfig,
) -> Result<()> {
    let m = load_mission(mission)?;
    let items = eecpp::mav::mission::items_for(&m, autopilot);
    let r = upload(link, &items, tcfg).await?;
    println!("uploaded {} items", r.items);
    let s = eecpp::mav::start::start_mission(link, Duration::from_secs(120), ccfg).await?;
    println!(
        "armed (after {} attempt(s), {:.0} s waiting for a position; was in {}); mission started",
        s.arm_attempts, s.waited_for_position_s, s.mode_before
    );
    let first = u16::from(autopilot == Autopilot::ArduPilot);
    let landed =
        eecpp::mav::follow::follow(link, &items, first, Duration::from_secs(4 * 3600), |p| {
            let how = if p.reported { "reached" } else { "passed" };
            println!("{how} item {} ({})", p.seq, command_name(p.command));
        })
        .await?;
    println!(
        "landed and disarmed: {} items flown ({} without their own MISSION_ITEM_REACHED), {:.0} s, up to {:.1} m",
        landed.items_passed, landed.inferred, landed.seconds, landed.max_alt_m
    );
    Ok(())
}
