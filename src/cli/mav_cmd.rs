//! `eecpp sim` (run the simulated autopilot) and `eecpp mav` (talk to an
//! autopilot: status, mission upload/download, fly a mission).

use super::runtime;
use crate::area::LatLon;
use crate::mav::command::{self, CommandConfig};
use crate::mav::mission::{TransferConfig, download, upload_mission};
use crate::mav::{Autopilot, Link, LinkConfig, LinkState};
use crate::mission::{Mission, read_qgc_plan, read_wpl};
use crate::sim::{SimAutopilot, SimConfig};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use mavlink::dialects::ardupilotmega::MavMessage;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Loopback TCP port (ArduPilot SITL uses 5760).
    #[arg(long, default_value_t = 5760)]
    pub port: u16,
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
    #[arg(long, default_value = "43.0008,-78.7890")]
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
    /// Upload, arm (waiting for the position estimate), AUTO, start; report progress until disarmed.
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
        port: args.port,
        ..SimConfig::default()
    };
    runtime()?.block_on(async {
        let sim = SimAutopilot::start(cfg)
            .await
            .with_context(|| format!("listening on 127.0.0.1:{}", args.port))?;
        println!(
            "simulated {} listening: connect with {}",
            if args.px4 { "PX4" } else { "ArduCopter" },
            sim.address()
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
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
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
                let (items, _) = download(&link, &tcfg).await?;
                let skip =
                    usize::from(target.autopilot == Autopilot::ArduPilot && !items.is_empty());
                let home = items
                    .first()
                    .map(|h| LatLon { lat: h.lat, lon: h.lon })
                    .unwrap_or(LatLon { lat: 0.0, lon: 0.0 });
                let m = Mission {
                    home,
                    home_alt_m: 0.0,
                    items: items[skip..].to_vec(),
                    speed_m_s: 0.0,
                };
                let text = serde_json::to_string_pretty(&crate::mission::write_qgc_plan(&m))?;
                match out {
                    Some(p) => std::fs::write(p, text)
                        .with_context(|| format!("writing {}", p.display()))?,
                    None => println!("{text}"),
                }
            }
            MavCommand::Fly { mission } => {
                let m = load_mission(mission)?;
                let mut events = link.subscribe();
                let r = upload_mission(&link, &m, &tcfg).await?;
                println!("uploaded {} items", r.items);
                let tries = command::arm_when_ready(&link, Duration::from_secs(120), &ccfg).await?;
                println!("armed (after {tries} attempt(s))");
                command::set_mode_auto(&link, &ccfg).await?;
                command::mission_start(&link, &ccfg).await?;
                println!("mission started");
                let mut telemetry = link.telemetry();
                loop {
                    tokio::select! {
                        e = events.recv() => {
                            if let Ok(inc) = e
                                && let MavMessage::MISSION_ITEM_REACHED(r) = inc.msg {
                                    println!("reached item {}", r.seq);
                                }
                        }
                        c = telemetry.changed() => {
                            if c.is_err() {
                                break;
                            }
                            let t = telemetry.borrow().clone();
                            if !t.armed && t.link == LinkState::Up && t.items_reached > 0 {
                                println!("landed and disarmed");
                                break;
                            }
                        }
                    }
                }
            }
        }
        link.shutdown();
        Ok(())
    })
}
