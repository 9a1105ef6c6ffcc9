//! The mission protocol's three exchanges as state machines (see
//! [`super::exchange`]): upload (MISSION_COUNT → the vehicle requests each
//! item → MISSION_ITEM_INT → MISSION_ACK), download (MISSION_REQUEST_LIST →
//! MISSION_COUNT → request each item → our MISSION_ACK) and clear. Only the
//! mission protocol's own messages from the target move a deadline:
//! telemetry keeps arriving after a lost final ACK and must not stall a
//! retry. Duplicate and out-of-order requests are answered; the legacy
//! MISSION_REQUEST counts like MISSION_REQUEST_INT (ArduCopter sends it).

use super::exchange::{Exchange, REASON_MORE, REASON_WAIT, Reasons, Step, short_name};
use super::link::Incoming;
use super::mission::{TransferConfig, TransferError, TransferReport, from_item_int, to_item_int};
use super::telemetry::Target;
use crate::mission::MissionItem;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::time::Duration;

const MISSION: apm::MavMissionType = apm::MavMissionType::MAV_MISSION_TYPE_MISSION;

/// Refusals for want of space retried, one second apart: right
/// after boot ArduPilot's mission storage is not ready ("Only 0 items are
/// supported") and the same upload succeeds seconds later.
pub const NO_SPACE_RETRIES: u32 = 30;
pub const NO_SPACE_PAUSE: Duration = Duration::from_secs(1);

fn result_name(r: apm::MavMissionResult) -> String {
    short_name(r, "MAV_MISSION_")
}

/// The mission-protocol message in `inc`, if it comes from the target.
fn from_target<'m>(inc: &'m Incoming, t: &Target) -> Option<&'m MavMessage> {
    (inc.from_system(t.system)).then_some(&inc.msg)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum UploadState {
    /// Answering the vehicle's requests.
    Sending,
    /// Refused: collecting the autopilot's reason.
    Refused(apm::MavMissionResult),
    /// Refused for want of space: waiting before starting over.
    Pausing,
}

/// Uploads `items` (seq 0 first) and waits for the vehicle's acceptance.
#[derive(Debug)]
pub struct Upload<'a> {
    items: &'a [MissionItem],
    target: Target,
    cfg: TransferConfig,
    state: UploadState,
    last_sent: Option<u16>,
    sent: Vec<bool>,
    tries: u32,
    no_space_left: u32,
    reasons: Reasons,
    report: TransferReport,
}

type UploadStep = Step<TransferReport, TransferError>;

impl<'a> Upload<'a> {
    pub fn new(items: &'a [MissionItem], target: Target, cfg: TransferConfig) -> Self {
        Upload {
            items,
            target,
            cfg,
            state: UploadState::Sending,
            last_sent: None,
            sent: vec![false; items.len()],
            tries: 0,
            no_space_left: NO_SPACE_RETRIES,
            reasons: Reasons::default(),
            report: TransferReport { items: items.len(), ..Default::default() },
        }
    }

    fn count(&self) -> u16 {
        u16::try_from(self.items.len()).unwrap_or(u16::MAX)
    }

    fn count_message(&self) -> MavMessage {
        MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
            count: self.count(),
            target_system: self.target.system,
            target_component: self.target.component,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    fn item_message(&self, seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(to_item_int(&self.items[usize::from(seq)], seq, &self.target))
    }

    fn answer_request(&mut self, seq: u16) -> UploadStep {
        let count = self.count();
        if seq >= count {
            return Step::Done(Err(TransferError::BadRequest { seq, count }));
        }
        self.tries = 0;
        if self.sent[usize::from(seq)] {
            self.report.duplicate_requests += 1;
        }
        self.sent[usize::from(seq)] = true;
        self.last_sent = Some(seq);
        Step::Send(vec![self.item_message(seq)], self.cfg.timeout)
    }
}

impl Exchange for Upload<'_> {
    type Output = TransferReport;
    type Error = TransferError;

    fn start(&mut self) -> UploadStep {
        Step::Send(vec![self.count_message()], self.cfg.timeout)
    }

    #[allow(deprecated)] // MISSION_REQUEST: ArduCopter still sends it
    fn on_message(&mut self, inc: &Incoming) -> UploadStep {
        let Some(msg) = from_target(inc, &self.target) else { return Step::Keep };
        match self.state {
            UploadState::Pausing => Step::Keep,
            UploadState::Refused(_) => {
                if self.reasons.after(msg) {
                    Step::Shorten(REASON_MORE)
                } else {
                    Step::Keep
                }
            }
            UploadState::Sending => match msg {
                MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == MISSION => {
                    self.answer_request(r.seq)
                }
                MavMessage::MISSION_REQUEST(r) if r.mission_type == MISSION => {
                    self.answer_request(r.seq)
                }
                MavMessage::MISSION_ACK(a) if a.mission_type == MISSION => {
                    if a.mavtype == apm::MavMissionResult::MAV_MISSION_ACCEPTED {
                        // Acceptance only answers this upload once its last
                        // item went out: before that it is a late ACK of an
                        // earlier transfer.
                        let last = self.sent.last().copied().unwrap_or(true);
                        return if last { Step::Done(Ok(self.report)) } else { Step::Keep };
                    }
                    self.state = UploadState::Refused(a.mavtype);
                    Step::Send(vec![], REASON_WAIT)
                }
                _ => Step::Keep,
            },
        }
    }

    fn on_timeout(&mut self) -> UploadStep {
        match self.state {
            UploadState::Refused(result) => {
                let name = result_name(result);
                let why = match self.reasons.text() {
                    Some(w) => format!("{name} ({w})"),
                    None => name,
                };
                if result == apm::MavMissionResult::MAV_MISSION_NO_SPACE && self.no_space_left > 0 {
                    self.no_space_left -= 1;
                    self.report.retries += 1;
                    self.state = UploadState::Pausing;
                    tracing::info!(refusal = %why, "mission upload refused; retrying in 1 s");
                    return Step::Send(vec![], NO_SPACE_PAUSE);
                }
                Step::Done(Err(TransferError::Rejected(why)))
            }
            UploadState::Pausing => {
                self.state = UploadState::Sending;
                self.sent.fill(false);
                self.last_sent = None;
                self.tries = 0;
                Step::Send(vec![self.count_message()], self.cfg.timeout)
            }
            UploadState::Sending => {
                self.tries += 1;
                self.report.retries += 1;
                if self.tries > self.cfg.retries {
                    return Step::Done(Err(TransferError::Timeout {
                        what: "the mission upload",
                        retries: self.cfg.retries,
                    }));
                }
                let again = match self.last_sent {
                    Some(seq) => self.item_message(seq),
                    None => self.count_message(),
                };
                Step::Send(vec![again], self.cfg.timeout)
            }
        }
    }
}

/// Downloads the vehicle's mission (all items, seq 0 first), then acknowledges it.
#[derive(Debug)]
pub struct Download {
    target: Target,
    cfg: TransferConfig,
    /// The vehicle's count, once it answered the list request.
    count: Option<u16>,
    items: Vec<MissionItem>,
    tries: u32,
    report: TransferReport,
}

type DownloadStep = Step<(Vec<MissionItem>, TransferReport), TransferError>;

impl Download {
    pub fn new(target: Target, cfg: TransferConfig) -> Self {
        Download {
            target,
            cfg,
            count: None,
            items: Vec::new(),
            tries: 0,
            report: TransferReport::default(),
        }
    }

    fn list_message(&self) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(apm::MISSION_REQUEST_LIST_DATA {
            target_system: self.target.system,
            target_component: self.target.component,
            mission_type: MISSION,
        })
    }

    fn next_seq(&self) -> u16 {
        u16::try_from(self.items.len()).unwrap_or(u16::MAX)
    }

    /// Requests the next item, or acknowledges the whole mission.
    fn request_next(&mut self) -> DownloadStep {
        self.tries = 0;
        let seq = self.next_seq();
        if Some(seq) == self.count {
            let ack = MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
                target_system: self.target.system,
                target_component: self.target.component,
                mavtype: apm::MavMissionResult::MAV_MISSION_ACCEPTED,
                mission_type: MISSION,
                opaque_id: 0,
            });
            self.report.items = self.items.len();
            let items = std::mem::take(&mut self.items);
            return Step::Finish(vec![ack], Ok((items, self.report)));
        }
        Step::Send(vec![self.request_message(seq)], self.item_wait(seq))
    }

    fn request_message(&self, seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(apm::MISSION_REQUEST_INT_DATA {
            seq,
            target_system: self.target.system,
            target_component: self.target.component,
            mission_type: MISSION,
        })
    }

    fn item_wait(&self, seq: u16) -> Duration {
        if seq == 0 { self.cfg.timeout } else { self.cfg.item_timeout }
    }
}

impl Exchange for Download {
    type Output = (Vec<MissionItem>, TransferReport);
    type Error = TransferError;

    fn start(&mut self) -> DownloadStep {
        Step::Send(vec![self.list_message()], self.cfg.timeout)
    }

    fn on_message(&mut self, inc: &Incoming) -> DownloadStep {
        let Some(msg) = from_target(inc, &self.target) else { return Step::Keep };
        match (self.count, msg) {
            (None, MavMessage::MISSION_COUNT(c)) if c.mission_type == MISSION => {
                self.count = Some(c.count);
                self.items.reserve(usize::from(c.count));
                self.request_next()
            }
            // ArduPilot refuses a download while someone uploads (DENIED).
            (None, MavMessage::MISSION_ACK(a))
                if a.mission_type == MISSION
                    && a.mavtype != apm::MavMissionResult::MAV_MISSION_ACCEPTED =>
            {
                Step::Done(Err(TransferError::Rejected(result_name(a.mavtype))))
            }
            (Some(_), MavMessage::MISSION_ITEM_INT(m)) if m.mission_type == MISSION => {
                if m.seq == self.next_seq() {
                    self.items.push(from_item_int(m));
                    self.request_next()
                } else {
                    self.report.duplicate_requests += 1;
                    Step::Keep
                }
            }
            _ => Step::Keep,
        }
    }

    fn on_timeout(&mut self) -> DownloadStep {
        self.tries += 1;
        self.report.retries += 1;
        if self.tries > self.cfg.retries {
            let what = if self.count.is_none() {
                "the mission list request"
            } else {
                "a mission item request"
            };
            return Step::Done(Err(TransferError::Timeout { what, retries: self.cfg.retries }));
        }
        match self.count {
            None => Step::Send(vec![self.list_message()], self.cfg.timeout),
            Some(_) => {
                let seq = self.next_seq();
                Step::Send(vec![self.request_message(seq)], self.item_wait(seq))
            }
        }
    }
}

/// Clears the vehicle's mission.
#[derive(Debug)]
pub struct Clear {
    target: Target,
    cfg: TransferConfig,
    tries: u32,
    report: TransferReport,
}

impl Clear {
    pub fn new(target: Target, cfg: TransferConfig) -> Self {
        Clear { target, cfg, tries: 0, report: TransferReport::default() }
    }

    fn message(&self) -> MavMessage {
        MavMessage::MISSION_CLEAR_ALL(apm::MISSION_CLEAR_ALL_DATA {
            target_system: self.target.system,
            target_component: self.target.component,
            mission_type: MISSION,
        })
    }
}

impl Exchange for Clear {
    type Output = TransferReport;
    type Error = TransferError;

    fn start(&mut self) -> UploadStep {
        Step::Send(vec![self.message()], self.cfg.timeout)
    }

    fn on_message(&mut self, inc: &Incoming) -> UploadStep {
        match from_target(inc, &self.target) {
            Some(MavMessage::MISSION_ACK(a)) if a.mission_type == MISSION => {
                if a.mavtype == apm::MavMissionResult::MAV_MISSION_ACCEPTED {
                    Step::Done(Ok(self.report))
                } else {
                    Step::Done(Err(TransferError::Rejected(result_name(a.mavtype))))
                }
            }
            _ => Step::Keep,
        }
    }

    fn on_timeout(&mut self) -> UploadStep {
        self.tries += 1;
        self.report.retries += 1;
        if self.tries > self.cfg.retries {
            return Step::Done(Err(TransferError::Timeout {
                what: "the mission clear",
                retries: self.cfg.retries,
            }));
        }
        Step::Send(vec![self.message()], self.cfg.timeout)
    }
}
