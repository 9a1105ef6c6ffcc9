//! What a passed navigation item means for the energy legs: the take-off
//! starts them, a waypoint ends one, anything else ends them.

use crate::area::LatLon;
use crate::mav::Autopilot;
use crate::mission::{MissionItem, cmd};

/// The first sequence number of a real item (ArduPilot's seq 0 is home).
pub fn first_item(autopilot: Option<Autopilot>) -> u16 {
    u16::from(autopilot != Some(Autopilot::Px4))
}

/// What a passed navigation item means for the legs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LegEvent {
    /// The take-off: legs start here (the vehicle's position).
    Start((f64, f64)),
    /// A waypoint: a leg ends at its position.
    Waypoint((f64, f64)),
    /// RTL, LAND and the rest: no more legs until the next take-off or waypoint.
    End,
}

/// Maps a passed item onto the legs; `None` when a position is missing.
pub fn leg_event(
    item: Option<&MissionItem>,
    vehicle: Option<(f64, f64)>,
    local: impl Fn(LatLon) -> Option<(f64, f64)>,
) -> Option<LegEvent> {
    match item.map(|i| i.command) {
        Some(cmd::NAV_TAKEOFF) => vehicle.map(LegEvent::Start),
        Some(cmd::NAV_WAYPOINT) => {
            let i = item?;
            local(LatLon { lat: i.lat, lon: i.lon }).map(LegEvent::Waypoint)
        }
        _ => Some(LegEvent::End),
    }
}
