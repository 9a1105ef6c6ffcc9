//! Carrying a flight across a restart of the daemon (systemd restarting it
//! after an upgrade, a watchdog timeout or a crash) while the vehicle flies:
//! what the daemon knows about the open flight is kept next to the store
//! (`flight-state.json`, rewritten every few seconds while a flight is open
//! and at shutdown), the flight file is left open, and the next daemon
//! carries on with the same flight — its coverage, replans and dropped
//! cells — when the autopilot is still armed in the same boot. Otherwise
//! the flight is closed from its samples, saying why.

use super::reports::ReplanReport;
use crate::area::{CellId, LatLon};
use crate::energy::EnergyModel;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What the daemon knew about the open flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightState {
    pub flight: u64,
    /// The autopilot (system id) and its clock when this was written.
    pub system: u8,
    pub boot_ms: u32,
    /// The flight's newest sample (daemon clock, µs) when this was written.
    pub last_sample_us: u64,
    /// The cells of the assignment covered so far.
    pub covered: Vec<CellId>,
    /// The first mission item not yet passed.
    pub mission_next: Option<u16>,
    pub replans: Vec<ReplanReport>,
    pub dropped: Vec<CellId>,
    pub plan_model: Option<EnergyModel>,
    /// Where the vehicle armed.
    pub home: Option<LatLon>,
    pub reserve_acted: bool,
    pub segments: usize,
}

/// Where the state of the open flight is kept.
pub fn path_for(store_dir: &Path) -> PathBuf {
    crate::store::beside(store_dir, "flight-state.json")
}

impl FlightState {
    /// The kept state, if any; a broken file is reported and not used.
    pub fn load(path: &Path) -> Result<Option<FlightState>, String> {
        match std::fs::read_to_string(path) {
            Ok(t) => serde_json::from_str(&t).map(Some).map_err(|e| {
                format!("{}: not a flight state ({e}); not carrying on with it", path.display())
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        let text = serde_json::to_string(self).map_err(|e| e.to_string())?;
        crate::store::write_atomically(path, &text)
    }

    /// Whether the vehicle is still in the flight this state belongs to:
    /// the same autopilot, armed, its clock not restarted since.
    pub fn same_flight(&self, system: u8, armed: bool, boot_ms: u32, reboots: u64) -> bool {
        armed && system == self.system && reboots == 0 && boot_ms >= self.boot_ms
    }
}

/// Removes the kept state (the flight closed).
pub fn forget(path: &Path) {
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => tracing::warn!("{}: cannot remove: {e}", path.display()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_round_trips_and_knows_its_flight() {
        let dir = std::env::temp_dir().join(format!("eecpp-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("flight-state.json");
        let s = FlightState {
            flight: 3,
            system: 1,
            boot_ms: 60_000,
            last_sample_us: 12_000_000,
            covered: vec![1, 2, 5],
            mission_next: Some(7),
            replans: Vec::new(),
            dropped: vec![9],
            plan_model: Some(EnergyModel::PAPER),
            home: Some(LatLon { lat: 43.0, lon: -78.8 }),
            reserve_acted: false,
            segments: 4,
        };
        s.save(&path).unwrap();
        assert_eq!(FlightState::load(&path).unwrap(), Some(s.clone()));
        assert!(s.same_flight(1, true, 61_000, 0));
        assert!(!s.same_flight(1, false, 61_000, 0), "landed meanwhile");
        assert!(!s.same_flight(1, true, 2_000, 0), "the autopilot rebooted");
        assert!(!s.same_flight(2, true, 61_000, 0), "another vehicle");
        std::fs::write(&path, "{").unwrap();
        assert!(FlightState::load(&path).is_err());
        forget(&path);
        assert_eq!(FlightState::load(&path).unwrap(), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
