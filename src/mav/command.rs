//! Commands to the autopilot (COMMAND_LONG), each waiting for its
//! COMMAND_ACK with a timeout and resends: arm/disarm, AUTO, mission start,
//! set current item, RTL, and the message-rate request.

use super::link::{Incoming, Link, LinkError};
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

/// How long the STATUSTEXT explaining a refusal may take to follow its
/// COMMAND_ACK (ArduPilot sends the reason after the answer).
const REASON_WAIT: Duration = Duration::from_millis(500);

/// Sends a command and waits for its acknowledgement (IN_PROGRESS keeps waiting).
pub async fn command(
    link: &Link,
    cmd: apm::MavCmd,
    params: [f32; 7],
    cfg: &CommandConfig,
) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    let mut rx = link.subscribe();
    let mut before: Option<String> = None;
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
                                let after = reason_after(&mut rx, t.system).await;
                                return Err(CommandError::Refused {
                                    command: name(cmd),
                                    result: format!("{r:?}")
                                        .trim_start_matches("MAV_RESULT_")
                                        .to_string(),
                                    reason: after.or(before),
                                });
                            }
                        }
                    }
                    MavMessage::STATUSTEXT(s) if inc.header.system_id as u8 == t.system => {
                        before = status_text(&s);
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

fn status_text(s: &apm::STATUSTEXT_DATA) -> Option<String> {
    let t = s.text.to_str().ok()?.trim_end_matches('\0').trim().to_string();
    (!t.is_empty()).then_some(t)
}

/// The STATUSTEXTs that follow a refusal (joined), waiting up to
/// [`REASON_WAIT`] for the first and a little for any that come with it.
pub(crate) async fn reason_after(
    rx: &mut broadcast::Receiver<Incoming>,
    system: u8,
) -> Option<String> {
    let mut texts: Vec<String> = Vec::new();
    let mut deadline = Instant::now() + REASON_WAIT;
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        match tokio::time::timeout(left, rx.recv()).await {
            Ok(Ok(inc)) if inc.header.system_id as u8 == system => {
                if let MavMessage::STATUSTEXT(s) = &inc.msg
                    && let Some(t) = status_text(s)
                {
                    if !texts.contains(&t) {
                        texts.push(t);
                    }
                    deadline = deadline.min(Instant::now() + Duration::from_millis(150));
                }
            }
            Ok(Ok(_)) | Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
            Ok(Err(broadcast::error::RecvError::Closed)) | Err(_) => break,
        }
    }
    (!texts.is_empty()).then(|| texts.join("; "))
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

/// Whether a refusal to arm will not pass by waiting (the mode is not
/// armable: the caller must change it first).
fn permanent(e: &CommandError) -> bool {
    matches!(e, CommandError::Refused { reason: Some(r), .. } if r.contains("not armable"))
}

/// Arms, retrying while the autopilot refuses for a reason that passes
/// (no position estimate yet, ~40 s after a cold start); the last refusal
/// reason is reported. A refusal that waiting cannot cure ("AUTO mode not
/// armable") is reported at once.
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
            Err(e @ CommandError::Refused { .. })
                if start.elapsed() < give_up_after && !permanent(&e) =>
            {
                tracing::info!("arming refused, retrying: {e}");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(Duration::from_secs(4));
            }
            Err(e) => return Err(e),
        }
    }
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

/// Switches to a mode ArduCopter arms in with a position and leaves for
/// AUTO on the ground: GUIDED (custom mode 4). PX4 needs none.
pub async fn set_mode_guided(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    command(link, apm::MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0], cfg).await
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
