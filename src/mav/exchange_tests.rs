//! The exchanges on plain values: a scripted vehicle answers what the
//! machine sends, a seeded "air" loses, duplicates and reorders messages,
//! and a wait with nothing in the inbox is a timeout. No socket, no clock,
//! the same result on every run.
#![allow(deprecated)] // MISSION_REQUEST, as ArduCopter sends it
#![allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // test data

use super::command::{CommandConfig, CommandError, CommandExchange};
use super::exchange::{self, Exchange, Port, Step};
use super::link::{Incoming, LinkError};
use super::mission::{
    Clear, Download, NO_SPACE_RETRIES, TransferConfig, TransferError, Upload, from_item_int,
    to_item_int,
};
use super::telemetry::{Autopilot, Target};
use crate::mission::{MissionItem, cmd, frame};
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::collections::VecDeque;
use std::time::Duration;

const VEHICLE: u8 = 1;
const TARGET: Target = Target { system: VEHICLE, component: 1, autopilot: Autopilot::ArduPilot };

/// Loss and reordering, from a seed.
struct Air {
    state: u64,
    loss: f64,
    reorder: bool,
}

impl Air {
    fn clear() -> Self {
        Air { state: 1, loss: 0.0, reorder: false }
    }
    fn lossy(seed: u64, loss: f64) -> Self {
        Air { state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1, loss, reorder: false }
    }
    fn lost(&mut self) -> bool {
        // xorshift64*: deterministic for a seed.
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let r = (self.state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        r < self.loss
    }
}

/// What the machine did.
#[derive(Default)]
struct Trace {
    sent: Vec<MavMessage>,
    timeouts: u32,
    /// The waits it asked for, in order (Send and Shorten).
    waits: Vec<Duration>,
}

fn incoming(system: u8, msg: MavMessage) -> Incoming {
    Incoming {
        header: MavHeader { system_id: u32::from(system), component_id: 1, sequence: 0 },
        msg,
    }
}

/// Runs `x` against `vehicle` (which answers each message that gets
/// through with messages from a system id) over `air`.
fn drive<X: Exchange>(
    x: &mut X,
    vehicle: &mut dyn FnMut(&MavMessage) -> Vec<(u8, MavMessage)>,
    air: &mut Air,
) -> (Result<X::Output, X::Error>, Trace) {
    let mut trace = Trace::default();
    let mut inbox: VecDeque<(u8, MavMessage)> = VecDeque::new();
    let mut step = x.start();
    for _ in 0..1_000_000 {
        let out = match step {
            Step::Done(r) => return (r, trace),
            Step::Finish(messages, r) => {
                for m in messages {
                    vehicle(&m);
                    trace.sent.push(m);
                }
                return (r, trace);
            }
            Step::Send(messages, wait) => {
                trace.waits.push(wait);
                messages
            }
            Step::Shorten(wait) => {
                trace.waits.push(wait);
                vec![]
            }
            Step::Keep => vec![],
        };
        for m in out {
            if !air.lost() {
                for reply in vehicle(&m) {
                    if !air.lost() {
                        inbox.push_back(reply);
                    }
                }
            }
            trace.sent.push(m);
        }
        if air.reorder && inbox.len() >= 2 {
            inbox.swap(0, 1);
        }
        step = match inbox.pop_front() {
            Some((system, msg)) => x.on_message(&incoming(system, msg)),
            None => {
                trace.timeouts += 1;
                x.on_timeout()
            }
        };
    }
    panic!("the exchange never ended");
}

fn statustext(text: &str) -> MavMessage {
    let mut data = apm::STATUSTEXT_DATA::DEFAULT;
    data.severity = apm::MavSeverity::MAV_SEVERITY_WARNING;
    data.text = text.into();
    MavMessage::STATUSTEXT(data)
}

fn ack(command: apm::MavCmd, result: apm::MavResult) -> MavMessage {
    let mut a = apm::COMMAND_ACK_DATA::DEFAULT;
    a.command = command;
    a.result = result;
    MavMessage::COMMAND_ACK(a)
}

fn telemetry() -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA::DEFAULT)
}

const ARM: apm::MavCmd = apm::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;

fn arm_exchange() -> CommandExchange {
    let cfg = CommandConfig { timeout: Duration::from_millis(1500), retries: 3 };
    CommandExchange::new(ARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], TARGET, cfg)
}

fn confirmation(m: &MavMessage) -> Option<u8> {
    match m {
        MavMessage::COMMAND_LONG(c) => Some(c.confirmation),
        _ => None,
    }
}

#[test]
fn a_lost_command_is_resent_with_a_growing_confirmation() {
    let mut heard = 0;
    let mut vehicle = |m: &MavMessage| {
        heard += 1;
        // The first two never arrive (the vehicle "hears" them but stays silent).
        if heard <= 2 {
            vec![]
        } else {
            vec![(VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_ACCEPTED))]
        }
        .into_iter()
        .chain(confirmation(m).map(|_| (VEHICLE, telemetry())))
        .collect()
    };
    let (r, trace) = drive(&mut arm_exchange(), &mut vehicle, &mut Air::clear());
    assert!(r.is_ok(), "{r:?}");
    let confirmations: Vec<_> = trace.sent.iter().filter_map(confirmation).collect();
    assert_eq!(confirmations, [0, 1, 2]);
}

#[test]
fn acks_of_other_commands_and_systems_and_telemetry_are_not_the_answer() {
    let mut vehicle = |_: &MavMessage| {
        vec![
            (VEHICLE, ack(apm::MavCmd::MAV_CMD_DO_SET_MODE, apm::MavResult::MAV_RESULT_ACCEPTED)),
            (2, ack(ARM, apm::MavResult::MAV_RESULT_ACCEPTED)),
            (VEHICLE, telemetry()),
        ]
    };
    let (r, trace) = drive(&mut arm_exchange(), &mut vehicle, &mut Air::clear());
    assert!(matches!(r, Err(CommandError::Timeout { tries: 4, .. })), "{r:?}");
    assert_eq!(trace.sent.len(), 4);
    assert_eq!(trace.timeouts, 4);
}

#[test]
fn in_progress_restarts_the_wait_until_the_final_answer() {
    let mut n = 0;
    let mut vehicle = |_: &MavMessage| {
        n += 1;
        vec![
            (VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_IN_PROGRESS)),
            (VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_IN_PROGRESS)),
            (VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_ACCEPTED)),
        ]
    };
    let (r, trace) = drive(&mut arm_exchange(), &mut vehicle, &mut Air::clear());
    assert!(r.is_ok());
    assert_eq!(n, 1, "IN_PROGRESS is no reason to resend");
    assert_eq!(trace.waits.len(), 3, "the first wait and one restart per IN_PROGRESS");
}

#[test]
fn a_refusal_carries_the_texts_that_follow_it_else_the_one_before() {
    let mut vehicle = |_: &MavMessage| {
        vec![
            (VEHICLE, statustext("PreArm: old news")),
            (VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_FAILED)),
            (VEHICLE, telemetry()),
            (VEHICLE, statustext("Arm: AUTO mode not armable")),
            (VEHICLE, statustext("Arm: AUTO mode not armable")),
            (2, statustext("another vehicle's words")),
        ]
    };
    let (r, trace) = drive(&mut arm_exchange(), &mut vehicle, &mut Air::clear());
    match r {
        Err(CommandError::Refused { command, result, reason }) => {
            assert_eq!(command, "COMPONENT_ARM_DISARM");
            assert_eq!(result, "FAILED");
            assert_eq!(reason.as_deref(), Some("Arm: AUTO mode not armable"));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(trace.sent.len(), 1, "a refusal is not resent");
    assert_eq!(trace.waits[1], exchange::REASON_WAIT);
    assert_eq!(trace.waits[2], exchange::REASON_MORE, "the first text shortens the wait");

    let mut silent_after = |_: &MavMessage| {
        vec![
            (VEHICLE, statustext("PreArm: Need Position Estimate")),
            (VEHICLE, ack(ARM, apm::MavResult::MAV_RESULT_TEMPORARILY_REJECTED)),
        ]
    };
    let (r, _) = drive(&mut arm_exchange(), &mut silent_after, &mut Air::clear());
    assert!(
        matches!(&r, Err(CommandError::Refused { reason: Some(w), .. }) if w == "PreArm: Need Position Estimate"),
        "{r:?}"
    );
}

/// ArduCopter's side of the mission protocol, as far as these tests need.
#[derive(Default)]
struct FakeCopter {
    stored: Vec<apm::MISSION_ITEM_INT_DATA>,
    receiving: Option<(u16, Vec<apm::MISSION_ITEM_INT_DATA>)>,
    /// Refuse this many uploads with NO_SPACE (storage not ready).
    no_space: u32,
    /// Ask for every item twice.
    double_requests: bool,
    /// Answer a download's list request with DENIED.
    deny_download: bool,
    acks_received: u32,
}

impl FakeCopter {
    fn request(seq: u16) -> MavMessage {
        let mut r = apm::MISSION_REQUEST_DATA::DEFAULT;
        r.seq = seq;
        MavMessage::MISSION_REQUEST(r)
    }

    fn mission_ack(result: apm::MavMissionResult) -> MavMessage {
        let mut a = apm::MISSION_ACK_DATA::DEFAULT;
        a.mavtype = result;
        MavMessage::MISSION_ACK(a)
    }

    fn handle(&mut self, m: &MavMessage) -> Vec<(u8, MavMessage)> {
        let mut out = vec![(VEHICLE, telemetry())];
        match m {
            MavMessage::MISSION_COUNT(c) => {
                if self.no_space > 0 {
                    self.no_space -= 1;
                    out.push((
                        VEHICLE,
                        Self::mission_ack(apm::MavMissionResult::MAV_MISSION_NO_SPACE),
                    ));
                    out.push((VEHICLE, statustext("Only 0 items are supported")));
                } else if c.count == 0 {
                    self.stored.clear();
                    out.push((
                        VEHICLE,
                        Self::mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED),
                    ));
                } else {
                    self.receiving = Some((c.count, Vec::new()));
                    out.push((VEHICLE, Self::request(0)));
                }
            }
            MavMessage::MISSION_ITEM_INT(it) => match &mut self.receiving {
                Some((count, got)) => {
                    // An item already held (our resend crossed the request)
                    // is answered with one request for the item still wanted.
                    if usize::from(it.seq) < got.len() {
                        let next = u16::try_from(got.len()).unwrap_or(u16::MAX);
                        out.push((VEHICLE, Self::request(next)));
                    } else if usize::from(it.seq) == got.len() {
                        got.push(it.clone());
                        if got.len() == usize::from(*count) {
                            self.stored = std::mem::take(got);
                            self.receiving = None;
                            out.push((
                                VEHICLE,
                                Self::mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED),
                            ));
                        } else {
                            let next = u16::try_from(got.len()).unwrap_or(u16::MAX);
                            out.push((VEHICLE, Self::request(next)));
                            if self.double_requests {
                                out.push((VEHICLE, Self::request(next)));
                            }
                        }
                    }
                }
                // The last item again: its ACK was lost.
                None if usize::from(it.seq) + 1 == self.stored.len() => {
                    out.push((
                        VEHICLE,
                        Self::mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED),
                    ));
                }
                None => {}
            },
            MavMessage::MISSION_REQUEST_LIST(_) if self.deny_download => {
                out.push((VEHICLE, Self::mission_ack(apm::MavMissionResult::MAV_MISSION_DENIED)));
            }
            MavMessage::MISSION_REQUEST_LIST(_) => {
                let mut c = apm::MISSION_COUNT_DATA::DEFAULT;
                c.count = u16::try_from(self.stored.len()).unwrap_or(u16::MAX);
                out.push((VEHICLE, MavMessage::MISSION_COUNT(c)));
            }
            MavMessage::MISSION_REQUEST_INT(r) => {
                if let Some(it) = self.stored.get(usize::from(r.seq)) {
                    out.push((VEHICLE, MavMessage::MISSION_ITEM_INT(it.clone())));
                }
            }
            MavMessage::MISSION_CLEAR_ALL(_) => {
                self.stored.clear();
                out.push((VEHICLE, Self::mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED)));
            }
            MavMessage::MISSION_ACK(_) => self.acks_received += 1,
            _ => {}
        }
        out
    }
}

fn waypoints(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            command: cmd::NAV_WAYPOINT,
            frame: frame::GLOBAL_RELATIVE_ALT,
            params: [0.0; 4],
            lat: 52.0 + i as f64 * 1e-4,
            lon: 13.0 - i as f64 * 1e-4,
            alt: 30.0 + (i % 7) as f64,
            autocontinue: true,
        })
        .collect()
}

fn stored_as_items(copter: &FakeCopter) -> Vec<MissionItem> {
    copter.stored.iter().map(from_item_int).collect()
}

fn same(a: &[MissionItem], b: &[MissionItem]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same_as(y))
}

#[test]
fn uploads_survive_twenty_percent_loss_each_way_on_every_seed() {
    let items = waypoints(60);
    let cfg = TransferConfig::default();
    let mut retries = 0;
    for seed in 0..200 {
        let mut copter = FakeCopter::default();
        let mut air = Air::lossy(seed, 0.2);
        let (r, _) =
            drive(&mut Upload::new(&items, TARGET, cfg), &mut |m| copter.handle(m), &mut air);
        let report = r.unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(same(&stored_as_items(&copter), &items), "seed {seed}: stored mission differs");
        retries += report.retries;
    }
    assert!(retries > 200, "the loss was felt: {retries} retries over 200 uploads");
}

#[test]
fn duplicate_and_reordered_requests_are_answered_and_counted() {
    let items = waypoints(20);
    let mut copter = FakeCopter { double_requests: true, ..Default::default() };
    let mut air = Air { reorder: true, ..Air::clear() };
    let (r, _) = drive(
        &mut Upload::new(&items, TARGET, TransferConfig::default()),
        &mut |m| copter.handle(m),
        &mut air,
    );
    let report = r.expect("upload");
    assert!(same(&stored_as_items(&copter), &items));
    assert!(report.duplicate_requests >= 19, "{report:?}");
}

#[test]
fn a_late_acceptance_from_an_earlier_upload_does_not_end_this_one() {
    let items = waypoints(5);
    let mut copter = FakeCopter::default();
    let mut first = true;
    let mut vehicle = |m: &MavMessage| {
        let mut out = Vec::new();
        if std::mem::take(&mut first) {
            out.push((
                VEHICLE,
                FakeCopter::mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED),
            ));
        }
        out.extend(copter.handle(m));
        out
    };
    let (r, _) = drive(
        &mut Upload::new(&items, TARGET, TransferConfig::default()),
        &mut vehicle,
        &mut Air::clear(),
    );
    assert!(r.is_ok(), "{r:?}");
    assert!(same(&stored_as_items(&copter), &items), "the upload ran to its end");
}

#[test]
fn storage_not_ready_is_waited_out_and_a_full_autopilot_is_reported_with_its_words() {
    let items = waypoints(4);
    let cfg = TransferConfig::default();
    let mut copter = FakeCopter { no_space: 3, ..Default::default() };
    let (r, trace) =
        drive(&mut Upload::new(&items, TARGET, cfg), &mut |m| copter.handle(m), &mut Air::clear());
    let report = r.expect("upload after the storage came up");
    assert_eq!(report.retries, 3);
    assert_eq!(trace.waits.iter().filter(|w| **w == Duration::from_secs(1)).count(), 3);
    assert!(same(&stored_as_items(&copter), &items));

    let mut full = FakeCopter { no_space: u32::MAX, ..Default::default() };
    let (r, trace) =
        drive(&mut Upload::new(&items, TARGET, cfg), &mut |m| full.handle(m), &mut Air::clear());
    match r {
        Err(TransferError::Rejected(why)) => {
            assert_eq!(why, "NO_SPACE (Only 0 items are supported)")
        }
        other => panic!("{other:?}"),
    }
    let counts = trace.sent.iter().filter(|m| matches!(m, MavMessage::MISSION_COUNT(_))).count();
    assert_eq!(counts as u32, NO_SPACE_RETRIES + 1);
}

#[test]
fn a_request_beyond_the_mission_is_an_error_naming_it() {
    let items = waypoints(3);
    let mut vehicle = |_: &MavMessage| vec![(VEHICLE, FakeCopter::request(7))];
    let (r, _) = drive(
        &mut Upload::new(&items, TARGET, TransferConfig::default()),
        &mut vehicle,
        &mut Air::clear(),
    );
    assert!(matches!(r, Err(TransferError::BadRequest { seq: 7, count: 3 })), "{r:?}");
}

#[test]
fn silence_ends_an_upload_after_the_configured_retries() {
    let items = waypoints(3);
    let cfg = TransferConfig { retries: 4, ..TransferConfig::default() };
    let mut vehicle = |_: &MavMessage| vec![(VEHICLE, telemetry())];
    let (r, trace) = drive(&mut Upload::new(&items, TARGET, cfg), &mut vehicle, &mut Air::clear());
    assert!(matches!(r, Err(TransferError::Timeout { retries: 4, .. })), "{r:?}");
    assert_eq!(trace.sent.len(), 5, "the count, then four resends of it");
}

#[test]
fn downloads_return_the_stored_mission_through_loss_and_acknowledge_it() {
    let items = waypoints(200);
    for seed in 0..40 {
        let mut copter = FakeCopter {
            stored: items
                .iter()
                .enumerate()
                .map(|(i, it)| to_item_int(it, i as u16, &TARGET))
                .collect(),
            ..Default::default()
        };
        let mut air = Air::lossy(seed, 0.2);
        let (r, trace) = drive(
            &mut Download::new(TARGET, TransferConfig::default()),
            &mut |m| copter.handle(m),
            &mut air,
        );
        let (got, report) = r.unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(same(&got, &items), "seed {seed}");
        assert_eq!(report.items, 200);
        assert!(matches!(trace.sent.last(), Some(MavMessage::MISSION_ACK(_))), "ends with our ACK");
        assert_eq!(copter.acks_received, 1);
    }
}

#[test]
fn a_denied_download_and_an_empty_mission() {
    let mut busy = FakeCopter { deny_download: true, ..Default::default() };
    let (r, _) = drive(
        &mut Download::new(TARGET, TransferConfig::default()),
        &mut |m| busy.handle(m),
        &mut Air::clear(),
    );
    assert!(matches!(&r, Err(TransferError::Rejected(w)) if w == "DENIED"), "{r:?}");

    let mut empty = FakeCopter::default();
    let (r, _) = drive(
        &mut Download::new(TARGET, TransferConfig::default()),
        &mut |m| empty.handle(m),
        &mut Air::clear(),
    );
    let (got, _) = r.expect("empty download");
    assert!(got.is_empty());
    assert_eq!(empty.acks_received, 1);
}

#[test]
fn a_clear_whose_answer_is_lost_is_resent() {
    let mut copter =
        FakeCopter { stored: vec![apm::MISSION_ITEM_INT_DATA::DEFAULT], ..Default::default() };
    let mut n = 0;
    let mut vehicle = |m: &MavMessage| {
        n += 1;
        let out = copter.handle(m);
        if n == 1 { vec![] } else { out }
    };
    let (r, trace) =
        drive(&mut Clear::new(TARGET, TransferConfig::default()), &mut vehicle, &mut Air::clear());
    assert_eq!(r.expect("clear").retries, 1);
    assert_eq!(trace.sent.len(), 2);
    assert!(copter.stored.is_empty());
}

/// A port with a vehicle behind it: telemetry every couple of
/// milliseconds, and an answer to the command's second try only.
struct ChattyPort {
    answered: Option<MavMessage>,
    sends: u32,
}

impl Port for ChattyPort {
    async fn send(&mut self, msg: &MavMessage) -> Result<(), LinkError> {
        self.sends += 1;
        if confirmation(msg) == Some(1) {
            self.answered = Some(ack(ARM, apm::MavResult::MAV_RESULT_ACCEPTED));
        }
        Ok(())
    }

    async fn recv(&mut self, deadline: tokio::time::Instant) -> Option<Incoming> {
        if let Some(a) = self.answered.take() {
            return Some(incoming(VEHICLE, a));
        }
        let next = tokio::time::Instant::now() + Duration::from_millis(2);
        if next >= deadline {
            tokio::time::sleep_until(deadline).await;
            return None;
        }
        tokio::time::sleep_until(next).await;
        Some(incoming(VEHICLE, telemetry()))
    }
}

#[tokio::test]
async fn the_driver_keeps_the_deadline_while_telemetry_streams() {
    let cfg = CommandConfig { timeout: Duration::from_millis(40), retries: 3 };
    let x = CommandExchange::new(ARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], TARGET, cfg);
    let mut port = ChattyPort { answered: None, sends: 0 };
    let r = tokio::time::timeout(Duration::from_secs(2), exchange::run(&mut port, x)).await;
    assert!(matches!(r, Ok(Ok(()))), "telemetry must not hold off the resend: {r:?}");
    assert_eq!(port.sends, 2);
}
