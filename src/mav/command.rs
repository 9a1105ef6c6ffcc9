//! Commands to the autopilot (COMMAND_LONG), each waiting for its
//! COMMAND_ACK with a timeout and resends: arm/disarm, AUTO, mission start,
//! set current item, RTL, and the message-rate request.

use super::link::{Link, LinkError};
use super::telemetry::Autopilot;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::time::Duration;
use tokio::sync::broadcast;
use tokio::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("no autopilot on the link yet")]
    NoAutopilot,
    #[error("{command} got no COMMAND_ACK after {tries} tries")]
    Timeout { command: String, tries: u32 },
    #[error("{command} refused: {result}{}", reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default())]
    Refused { command: String, result: String, reason: Option<String> },
}

/// Timeout and resends of a command.
#[derive(Clone, Copy, Debug)]
pub struct CommandConfig {
    pub timeout: Duration,
    pub retries: u32,
}

impl Default for CommandConfig {
    fn default() -> Self {
        CommandConfig { timeout: Duration::from_millis(1500), retries: 3 }
    }
}

fn name(c: apm::MavCmd) -> String {
    format!("{c:?}").trim_start_matches("MAV_CMD_").to_string()
}

/// Sends a command and waits for its acknowledgement (IN_PROGRESS keeps waiting).
pub async fn command(
    link: &Link,
    cmd: apm::MavCmd,
    params: [f32; 7],
    cfg: &CommandConfig,
) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    let mut rx = link.subscribe();
    let mut text: Option<String> = None;
    for attempt in 0..=cfg.retries {
        let msg = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command: cmd,
            target_system: t.system,
            target_component: t.component,
            confirmation: attempt.min(255) as u8,
        });
        link.send(&msg).await?;
        let mut deadline = Instant::now() + cfg.timeout;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match tokio::time::timeout(left, rx.recv()).await {
                Ok(Ok(inc)) => match inc.msg {
                    MavMessage::COMMAND_ACK(a)
                        if a.command == cmd && inc.header.system_id as u8 == t.system =>
                    {
                        match a.result {
                            apm::MavResult::MAV_RESULT_ACCEPTED => return Ok(()),
                            apm::MavResult::MAV_RESULT_IN_PROGRESS => {
                                deadline = Instant::now() + cfg.timeout
                            }
                            r => {
                                return Err(CommandError::Refused {
                                    command: name(cmd),
                                    result: format!("{r:?}")
                                        .trim_start_matches("MAV_RESULT_")
                                        .to_string(),
                                    reason: text,
                                });
                            }
                        }
                    }
                    MavMessage::STATUSTEXT(s) => {
                        if let Ok(x) = s.text.to_str() {
                            text = Some(x.trim_end_matches('\0').to_string());
                        }
                    }
                    _ => {}
                },
                Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
                Ok(Err(broadcast::error::RecvError::Closed)) | Err(_) => break,
            }
        }
    }
    Err(CommandError::Timeout { command: name(cmd), tries: cfg.retries + 1 })
}

pub async fn arm(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(
        link,
        apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        cfg,
    )
    .await
}

pub async fn disarm(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(link, apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7], cfg).await
}

/// Arms, retrying while the autopilot refuses for a reason that passes
/// (no position estimate yet, ~40 s after a cold start); the last refusal
/// reason is reported.
pub async fn arm_when_ready(
    link: &Link,
    give_up_after: Duration,
    cfg: &CommandConfig,
) -> Result<u32, CommandError> {
    let start = Instant::now();
    let mut attempts = 0;
    let mut wait = Duration::from_millis(250);
    loop {
        attempts += 1;
        match arm(link, cfg).await {
            Ok(()) => return Ok(attempts),
            Err(e @ CommandError::Refused { .. }) if start.elapsed() < give_up_after => {
                tracing::info!("arming refused, retrying: {e}");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(4));
            }
            Err(e) => return Err(e),
        }
    }
}

/// Arms (as [`arm_when_ready`]), switches to AUTO and starts the mission;
/// returns the arming attempts, or which step failed and why.
pub async fn arm_and_start(
    link: &Link,
    give_up_after: Duration,
    cfg: &CommandConfig,
) -> Result<u32, String> {
    let tries =
        arm_when_ready(link, give_up_after, cfg).await.map_err(|e| format!("arming: {e}"))?;
    set_mode_auto(link, cfg).await.map_err(|e| format!("AUTO: {e}"))?;
    mission_start(link, cfg).await.map_err(|e| format!("mission start: {e}"))?;
    Ok(tries)
}

/// Switches to the mission mode: ArduCopter AUTO (custom mode 3), PX4 AUTO.MISSION.
pub async fn set_mode_auto(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    let custom = 1.0; // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    let params = match t.autopilot {
        Autopilot::Px4 => [custom, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0],
        _ => [custom, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    };
    command(link, apm::MavCmd::MAV_CMD_DO_SET_MODE, params, cfg).await
}

/// Holds position: ArduCopter LOITER (custom mode 5), PX4 AUTO.LOITER.
pub async fn set_mode_hold(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    let custom = 1.0;
    let params = match t.autopilot {
        Autopilot::Px4 => [custom, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0],
        _ => [custom, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    };
    command(link, apm::MavCmd::MAV_CMD_DO_SET_MODE, params, cfg).await
}

/// Starts the mission (needed after AUTO: AUTO alone does not take off).
pub async fn mission_start(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(link, apm::MavCmd::MAV_CMD_MISSION_START, [0.0; 7], cfg).await
}

/// Makes `seq` the current mission item.
pub async fn set_current(link: &Link, seq: u16, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(
        link,
        apm::MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        [f32::from(seq), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        cfg,
    )
    .await
}

pub async fn return_to_launch(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(link, apm::MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7], cfg).await
}
