//! Commands to the autopilot (COMMAND_LONG), each an [`Exchange`] waiting
//! for its COMMAND_ACK with a timeout and resends: arm/disarm, mode changes,
//! mission start, set current item, RTL.

use super::exchange::{
    self, Exchange, LinkPort, REASON_MORE, REASON_WAIT, Reasons, Step, short_name,
};
use super::flight_mode::FlightMode;
use super::link::{Incoming, Link, LinkError};
use super::telemetry::Target;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::time::Duration;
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
    short_name(c, "MAV_CMD_")
}

/// One COMMAND_LONG until its COMMAND_ACK: resent (with a growing
/// `confirmation`) after each silent wait, IN_PROGRESS restarts the wait,
/// an ACK for another command or from another system is not ours, and a
/// refusal waits briefly for the autopilot's STATUSTEXT saying why.
#[derive(Debug)]
pub struct CommandExchange {
    cmd: apm::MavCmd,
    params: [f32; 7],
    target: Target,
    cfg: CommandConfig,
    attempt: u32,
    refused: Option<apm::MavResult>,
    reasons: Reasons,
}

impl CommandExchange {
    pub fn new(cmd: apm::MavCmd, params: [f32; 7], target: Target, cfg: CommandConfig) -> Self {
        CommandExchange {
            cmd,
            params,
            target,
            cfg,
            attempt: 0,
            refused: None,
            reasons: Reasons::default(),
        }
    }

    fn message(&self) -> MavMessage {
        let p = self.params;
        MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: self.cmd,
            target_system: self.target.system,
            target_component: self.target.component,
            confirmation: u8::try_from(self.attempt).unwrap_or(u8::MAX),
        })
    }
}

type CommandStep = Step<(), CommandError>;

impl Exchange for CommandExchange {
    type Output = ();
    type Error = CommandError;

    fn start(&mut self) -> CommandStep {
        Step::Send(vec![self.message()], self.cfg.timeout)
    }

    fn on_message(&mut self, inc: &Incoming) -> CommandStep {
        if !inc.from_system(self.target.system) {
            return Step::Keep;
        }
        if self.refused.is_some() {
            return if self.reasons.after(&inc.msg) {
                Step::Shorten(REASON_MORE)
            } else {
                Step::Keep
            };
        }
        match &inc.msg {
            MavMessage::COMMAND_ACK(a) if a.command == self.cmd => match a.result {
                apm::MavResult::MAV_RESULT_ACCEPTED => Step::Done(Ok(())),
                apm::MavResult::MAV_RESULT_IN_PROGRESS => Step::Send(vec![], self.cfg.timeout),
                r => {
                    self.refused = Some(r);
                    Step::Send(vec![], REASON_WAIT)
                }
            },
            m => {
                self.reasons.before(m);
                Step::Keep
            }
        }
    }

    fn on_timeout(&mut self) -> CommandStep {
        if let Some(r) = self.refused {
            return Step::Done(Err(CommandError::Refused {
                command: name(self.cmd),
                result: short_name(r, "MAV_RESULT_"),
                reason: self.reasons.text(),
            }));
        }
        self.attempt += 1;
        if self.attempt > self.cfg.retries {
            return Step::Done(Err(CommandError::Timeout {
                command: name(self.cmd),
                tries: self.cfg.retries + 1,
            }));
        }
        Step::Send(vec![self.message()], self.cfg.timeout)
    }
}

/// Sends a command and waits for its acknowledgement (IN_PROGRESS keeps waiting).
pub async fn command(
    link: &Link,
    cmd: apm::MavCmd,
    params: [f32; 7],
    cfg: &CommandConfig,
) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    exchange::run(&mut LinkPort::new(link), CommandExchange::new(cmd, params, t, *cfg)).await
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

/// Switches to `mode` (MAV_CMD_DO_SET_MODE with its custom mode).
pub async fn set_mode(
    link: &Link,
    mode: FlightMode,
    cfg: &CommandConfig,
) -> Result<(), CommandError> {
    let [enabled, custom, sub] = mode.set_mode_params().ok_or_else(|| CommandError::Refused {
        command: name(apm::MavCmd::MAV_CMD_DO_SET_MODE),
        result: "NOT_SENT".to_string(),
        reason: Some(format!("{mode} cannot be asked for")),
    })?;
    let params = [enabled, custom, sub, 0.0, 0.0, 0.0, 0.0];
    command(link, apm::MavCmd::MAV_CMD_DO_SET_MODE, params, cfg).await
}

/// Switches to the mission mode: ArduCopter AUTO, PX4 AUTO.MISSION.
pub async fn set_mode_auto(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    set_mode(link, FlightMode::mission(t.autopilot), cfg).await
}

/// Switches to a mode ArduCopter arms in with a position and leaves for
/// AUTO on the ground: GUIDED. PX4 needs none.
pub async fn set_mode_guided(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    set_mode(link, FlightMode::GUIDED, cfg).await
}

/// Holds position: ArduCopter LOITER, PX4 AUTO.LOITER.
pub async fn set_mode_hold(link: &Link, cfg: &CommandConfig) -> Result<(), CommandError> {
    let t = link.target().ok_or(CommandError::NoAutopilot)?;
    set_mode(link, FlightMode::hold(t.autopilot), cfg).await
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
