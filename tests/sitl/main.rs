//! The real-autopilot suite: ArduCopter 4.5.7 SITL, started per test from
//! `EECPP_SITL_DIR` through its loopback-only start script, against the
//! link, `eecpp mav fly`, the daemon binary and calibration flights. Each
//! test asserts what the vehicle itself reported (its track, STATUSTEXTs,
//! MISSION_CURRENT) through an observer on a port of its own.
//!
//! Run with `EECPP_SITL_DIR=../shared/sitl cargo test --release --features sitl --test sitl`.
//! Without `EECPP_SITL_DIR` every test fails: this suite exists to run
//! against the real thing.

mod calibration;
mod daemon;
mod faults;
#[path = "../common/gcs_probe.rs"]
mod gcs_probe;
mod ground_station;
mod harness;
mod link_and_fly;
mod survey;
#[path = "../common/test_dir.rs"]
mod test_dir;
