//! # eecpp — energy-efficient coverage path planning for drone teams
//!
//! Crate map (see `ARCHITECTURE.md` for the longer tour):
//!
//! - [`energy`] — the paper's model: λ kJ per metre, γ kJ per degree of turn;
//!   evaluation of any flown polyline; refitting λ and γ from measured legs.
//! - [`area`] — areas to survey: ASCII maps, GeoJSON, QGroundControl plans →
//!   a grid of free and obstacle cells, legal moves, the local metric frame.
//! - [`plan`] — one drone's tour: turn-aware links, LKH-D, the raster and DLS
//!   baselines, the exact solver, and the validator every plan passes.
//! - [`mission`] — tours as autopilot missions: QGC `.plan` and WPL 110 files.
//! - [`picture`] — SVG briefing pictures of a fleet plan.
//! - [`charts`] — plotted charts (power and energy of a flight).
//! - [`sense`] — ADS1115 + four ACS712 current sensors over I²C: sampling
//!   thread, conversion, zero calibration, a simulated ADC.
//! - [`clock`] — the monotonic clock abstraction.
//! - [`store`] — the energy log: append-only CRC-framed flight files, a
//!   `sled` index rebuilt from them when needed.
//! - [`mav`] — the MAVLink link to the autopilot: connection, heartbeat,
//!   telemetry, mission transfer, commands.
//! - [`sim`] — a simulated autopilot on a loopback socket, with a
//!   ground-truth energy model driving a simulated ADC.
//! - [`calib`] — calibration flights: the paper's patterns as a mission,
//!   the fit of λ and γ from the tagged legs, the Fig. 2 plots.
//! - [`daemon`] — the onboard service: energy log, legs, refit of λ and γ,
//!   onboard replan and upload, reserve, GCS display, control API, systemd.
//! - [`survey`] — camera footprint and cell size, camera triggers, flight
//!   time and battery estimates.
//! - [`simulate`] — the whole system in one process in accelerated time.
//! - `cli` (in the binary, `src/main.rs`) — the `eecpp` command line.
//!
//! The planner (`energy`, `area`, `plan`) is pure and deterministic for a
//! seed: no I/O beyond reading the area file, no async, no hardware.

pub mod area;
pub mod calib;
pub mod charts;
pub mod clock;
pub mod daemon;
pub mod energy;
pub mod fleet_report;
pub mod http_client;
pub mod limited;
pub mod mav;
pub mod mission;
pub mod picture;
pub mod plan;
pub mod pull;
pub mod render;
pub mod sense;
pub mod sim;
pub mod simulate;
pub mod store;
pub mod survey;
pub mod tls_pin;
