//! The MAVLink link to the Pixhawk (ArduPilot Copter or PX4) over the
//! `mavlink` crate (MAVLink 2, ardupilotmega + common), async on tokio:
//! connection strings, the supervised link with heartbeat and telemetry,
//! the mission transfer protocol and commands.
// Protocol fields are narrow (u8 ids, u16 counts): every narrowing is checked.
#![deny(clippy::cast_possible_truncation, clippy::cast_sign_loss)]

mod address;
pub mod command;
pub mod exchange;
mod flight_mode;
pub mod follow;
mod link;
pub mod message_ids;
pub mod mission;
mod mission_exchange;
pub mod progress;
pub mod start;
mod telemetry;

pub use address::{Address, Transport, parse_address};
pub use flight_mode::{FlightMode, Px4Mode};
pub use link::{Incoming, Link, LinkConfig, LinkError, LinkStats, default_streams};
pub use telemetry::{Autopilot, Home, LinkState, Position, Target, Telemetry, is_autopilot};

/// The dialect every message goes through (ardupilotmega includes common).
pub use mavlink::dialects::ardupilotmega as dialect;

#[cfg(test)]
mod exchange_tests;
