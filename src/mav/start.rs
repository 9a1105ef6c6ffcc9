//! Starting an uploaded mission on the ground, the way a real ArduCopter
//! accepts it (see `shared/reference/autopilot-behaviour.md`): wait until
//! the vehicle has a position to fly from (ArduCopter boots in STABILIZE,
//! which arms without one, and then refuses AUTO), leave AUTO for GUIDED
//! (the vehicle is still in AUTO after the last mission, and AUTO is not
//! armable), arm (retrying while it refuses for a passing reason), switch
//! to AUTO and send MISSION_START. If any step after arming fails the
//! motors are disarmed again: a failed start never leaves a vehicle armed
//! on the ground. Every refusal carries the autopilot's own reason.

use super::command::{self, CommandConfig, CommandError};
use super::flight_mode::FlightMode;
use super::link::Link;
use super::telemetry::{Autopilot, Telemetry};
use std::time::Duration;
use tokio::time::Instant;

/// What a start needed.
#[derive(Clone, Debug, PartialEq)]
pub struct StartReport {
    /// Seconds spent waiting for a position.
    pub waited_for_position_s: f64,
    pub arm_attempts: u32,
    /// The mode the vehicle was in before the start.
    pub mode_before: FlightMode,
}

/// Why a start failed, which step, and whether the motors were disarmed after it.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("no autopilot on the link")]
    NoAutopilot,
    #[error(
        "the vehicle is already flying (armed, {alt_m:.1} m above home): not starting it again"
    )]
    Flying { alt_m: f64 },
    #[error("no position to fly from after {waited_s:.0} s ({state})")]
    NoPosition { waited_s: f64, state: String },
    #[error("{step}: {error}{}", disarm_note(.disarmed))]
    Step { step: &'static str, error: CommandError, disarmed: Option<bool> },
    #[error("the vehicle did not switch to {want} (it reports {mode}){}", disarm_note(&Some(*.disarmed)))]
    NotInMission { want: FlightMode, mode: FlightMode, disarmed: bool },
    #[error("the vehicle disarmed right after the start{}", .reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default())]
    DisarmedAfterStart { reason: Option<String> },
}

fn disarm_note(d: &Option<bool>) -> &'static str {
    match d {
        None => "",
        Some(true) => "; the motors were disarmed again",
        Some(false) => "; DISARMING FAILED TOO: disarm from the ground station",
    }
}

fn position_state(t: &Telemetry) -> String {
    let fix = t.gps_fix.map_or("no GPS report".to_string(), |f| format!("GPS fix type {f}"));
    let ekf = t.ekf_flags.map_or("no EKF report".to_string(), |f| format!("EKF flags {f:#06x}"));
    let pos = if t.position.is_some() { "position" } else { "no position" };
    let home = if t.home.is_some() { "home set" } else { "no home yet" };
    format!("{pos}, {home}, {fix}, {ekf}")
}

/// Waits until the vehicle reports a position it can fly from, up to `limit`.
pub async fn wait_for_position(link: &Link, limit: Duration) -> Result<f64, StartError> {
    let started = Instant::now();
    let mut rx = link.telemetry();
    let ready = tokio::time::timeout(limit, rx.wait_for(|t| t.position_ready()))
        .await
        .is_ok_and(|r| r.is_ok());
    match ready {
        true => Ok(started.elapsed().as_secs_f64()),
        false => Err(StartError::NoPosition {
            waited_s: started.elapsed().as_secs_f64(),
            state: position_state(&link.telemetry().borrow()),
        }),
    }
}

/// Disarms, a few times if need be; whether it worked.
async fn disarm_after_failure(link: &Link, cfg: &CommandConfig) -> bool {
    for _ in 0..3 {
        match command::disarm(link, cfg).await {
            Ok(()) => return true,
            Err(e) => tracing::warn!("disarming after a failed start: {e}"),
        }
    }
    !link.telemetry().borrow().armed
}

/// Starts the uploaded mission: position, GUIDED, arm, AUTO, MISSION_START.
/// `give_up_after` bounds the waits for a position and for arming.
pub async fn start_mission(
    link: &Link,
    give_up_after: Duration,
    cfg: &CommandConfig,
) -> Result<StartReport, StartError> {
    let t = link.telemetry().borrow().clone();
    let target = t.target.ok_or(StartError::NoAutopilot)?;
    if t.armed
        && let Some(p) = t.position.filter(|p| p.rel_alt_m > 1.0)
    {
        return Err(StartError::Flying { alt_m: p.rel_alt_m });
    }
    let mode_before = t.mode;
    let started = Instant::now();
    let waited = wait_for_position(link, give_up_after).await?;
    let px4 = target.autopilot == Autopilot::Px4;
    if !px4 && !t.armed && t.mode != FlightMode::GUIDED && t.mode != FlightMode::LOITER {
        // AUTO is not armable and STABILIZE arms without a position: arm in GUIDED.
        command::set_mode_guided(link, cfg).await.map_err(|error| StartError::Step {
            step: "GUIDED",
            error,
            disarmed: None,
        })?;
    }
    let left = give_up_after.saturating_sub(started.elapsed()).max(Duration::from_secs(5));
    let arm_attempts = if link.telemetry().borrow().armed {
        0
    } else {
        command::arm_when_ready(link, left, cfg).await.map_err(|error| StartError::Step {
            step: "arming",
            error,
            disarmed: None,
        })?
    };
    if let Err(error) = command::set_mode_auto(link, cfg).await {
        let disarmed = disarm_after_failure(link, cfg).await;
        return Err(StartError::Step { step: "AUTO", error, disarmed: Some(disarmed) });
    }
    if let Err(error) = command::mission_start(link, cfg).await {
        let disarmed = disarm_after_failure(link, cfg).await;
        return Err(StartError::Step { step: "mission start", error, disarmed: Some(disarmed) });
    }
    // The heartbeat (1 Hz) must show the vehicle armed in the mission mode:
    // an ACK is not a mode change.
    let mut rx = link.telemetry();
    let shown = tokio::time::timeout(
        Duration::from_secs(5),
        rx.wait_for(|t| t.in_mission_mode() && t.armed),
    )
    .await
    .is_ok_and(|r| r.is_ok());
    let now = link.telemetry().borrow().clone();
    if !now.armed {
        return Err(StartError::DisarmedAfterStart { reason: now.status_text });
    }
    if !shown || !now.in_mission_mode() {
        let disarmed = if now.armed { disarm_after_failure(link, cfg).await } else { true };
        return Err(StartError::NotInMission {
            want: FlightMode::mission(target.autopilot),
            mode: now.mode,
            disarmed,
        });
    }
    Ok(StartReport { waited_for_position_s: waited, arm_attempts, mode_before })
}
