//! State the daemon's tasks hand each other through `watch` channels: the
//! vehicle's mission as known, the coverage of the present flight, the
//! policy's upload hold. Plain data in its own module, so the monitor and
//! the policy never import each other.

use crate::mav::Autopilot;
use crate::mission::MissionItem;
use std::sync::Arc;

/// The vehicle's mission as this daemon knows it (seq 0 first).
#[derive(Clone, Debug, Default)]
pub struct KnownMission {
    pub items: Vec<MissionItem>,
    pub autopilot: Option<Autopilot>,
    /// Bumped on every change.
    pub version: u64,
}

/// The covered cells of the present flight, as the replanner sees them.
#[derive(Clone, Debug, Default)]
pub struct CoverageView {
    pub mask: Arc<Vec<bool>>,
    pub count: usize,
    /// Which assignment (version) the mask belongs to.
    pub assignment_version: u64,
    /// The first mission item not yet passed (the one being flown), from
    /// every REACHED and MISSION_CURRENT seen — fresher than MISSION_CURRENT alone.
    pub mission_next: Option<u16>,
}

/// The policy's own hold for an upload, until a moment: the monitor does
/// not take it for the vehicle leaving its mission.
pub type UploadHold = Arc<std::sync::Mutex<Option<std::time::Instant>>>;
