//! One request/answer exchange with the autopilot, written once: a protocol
//! (mission upload, download, clear, a command) is a plain state machine
//! that says what to send and how long to wait ([`Exchange`]), and
//! [`run`] drives it over any [`Port`] — the live [`Link`] in flight, a
//! scripted vehicle in the unit tests. The machines never see a socket or a
//! clock, so loss, duplicates, reordering and late answers are tested
//! deterministically on plain values.

use super::link::{Incoming, Link, LinkError};
use mavlink::dialects::ardupilotmega::MavMessage;
use std::time::Duration;
use tokio::sync::broadcast;
use tokio::time::Instant;

/// What a machine wants after an event.
#[derive(Debug)]
pub enum Step<T, E> {
    /// Nothing changes (a message that is not part of this exchange): keep
    /// waiting for the same deadline, so telemetry cannot stall a retry.
    Keep,
    /// Send these messages (maybe none) and wait this long from now.
    Send(Vec<MavMessage>, Duration),
    /// Wait no longer than this from now (an earlier deadline stands).
    Shorten(Duration),
    /// The exchange is over.
    Done(Result<T, E>),
    /// Send these last messages, and the exchange is over.
    Finish(Vec<MavMessage>, Result<T, E>),
}

/// A protocol exchange as a state machine.
pub trait Exchange {
    type Output;
    type Error: From<LinkError>;
    /// The first messages and wait.
    fn start(&mut self) -> Step<Self::Output, Self::Error>;
    /// A message from the link (any system: the machine filters).
    fn on_message(&mut self, msg: &Incoming) -> Step<Self::Output, Self::Error>;
    /// The wait ran out.
    fn on_timeout(&mut self) -> Step<Self::Output, Self::Error>;
}

/// Where an exchange sends and receives.
#[allow(async_fn_in_trait)] // used with concrete ports only, never boxed
pub trait Port {
    async fn send(&mut self, msg: &MavMessage) -> Result<(), LinkError>;
    /// The next message, or `None` once `deadline` passes (or the link closes).
    async fn recv(&mut self, deadline: Instant) -> Option<Incoming>;
}

/// Drives `exchange` to its end over `port`.
pub async fn run<X: Exchange>(
    port: &mut impl Port,
    mut exchange: X,
) -> Result<X::Output, X::Error> {
    let mut step = exchange.start();
    let mut deadline = Instant::now();
    loop {
        match step {
            Step::Done(result) => return result,
            Step::Finish(messages, result) => {
                for m in &messages {
                    port.send(m).await?;
                }
                return result;
            }
            Step::Keep => {}
            Step::Send(messages, wait) => {
                for m in &messages {
                    port.send(m).await?;
                }
                deadline = Instant::now() + wait;
            }
            Step::Shorten(wait) => deadline = deadline.min(Instant::now() + wait),
        }
        step = match port.recv(deadline).await {
            Some(msg) => exchange.on_message(&msg),
            None => exchange.on_timeout(),
        };
    }
}

/// The live link as a port. Subscribes at creation, so nothing the
/// autopilot answers to the first message is missed.
pub struct LinkPort<'a> {
    link: &'a Link,
    rx: broadcast::Receiver<Incoming>,
}

impl<'a> LinkPort<'a> {
    pub fn new(link: &'a Link) -> Self {
        LinkPort { link, rx: link.subscribe() }
    }
}

impl Port for LinkPort<'_> {
    async fn send(&mut self, msg: &MavMessage) -> Result<(), LinkError> {
        self.link.send(msg).await
    }

    async fn recv(&mut self, deadline: Instant) -> Option<Incoming> {
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            match tokio::time::timeout(left, self.rx.recv()).await {
                Ok(Ok(inc)) => return Some(inc),
                // Messages lost to a slow reader are like messages lost on the air.
                Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
                Ok(Err(broadcast::error::RecvError::Closed)) | Err(_) => return None,
            }
        }
    }
}

/// How long the STATUSTEXT explaining a refusal may take to follow the
/// refusal (ArduPilot sends its reason just after the answer)...
pub const REASON_WAIT: Duration = Duration::from_millis(500);
/// ...and how long after one text the next may still belong to it.
pub const REASON_MORE: Duration = Duration::from_millis(150);

/// The autopilot's own words around an answer: the last STATUSTEXT before
/// it, and the ones that follow a refusal.
#[derive(Debug, Default)]
pub struct Reasons {
    before: Option<String>,
    after: Vec<String>,
}

impl Reasons {
    /// Notes a STATUSTEXT seen while waiting for the answer.
    pub fn before(&mut self, msg: &MavMessage) {
        if let Some(t) = status_text(msg) {
            self.before = Some(t);
        }
    }

    /// Notes a STATUSTEXT after the refusal; true if it was one.
    pub fn after(&mut self, msg: &MavMessage) -> bool {
        match status_text(msg) {
            Some(t) => {
                if !self.after.contains(&t) {
                    self.after.push(t);
                }
                true
            }
            None => false,
        }
    }

    /// What the autopilot said: the texts after the refusal, else the one before.
    pub fn text(&mut self) -> Option<String> {
        if self.after.is_empty() {
            self.before.take()
        } else {
            Some(std::mem::take(&mut self.after).join("; "))
        }
    }
}

/// A STATUSTEXT's words, if the message is one and says anything.
pub fn status_text(msg: &MavMessage) -> Option<String> {
    let MavMessage::STATUSTEXT(s) = msg else { return None };
    let t = s.text.to_str().ok()?.trim_end_matches('\0').trim().to_string();
    (!t.is_empty()).then_some(t)
}

/// The dialect's name of an enum value without its prefix ("MAV_RESULT_DENIED" → "DENIED").
pub fn short_name(value: impl std::fmt::Debug, prefix: &str) -> String {
    let s = format!("{value:?}");
    s.strip_prefix(prefix).unwrap_or(&s).to_string()
}
