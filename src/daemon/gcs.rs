//! What the ground station sees of us: our energy as a BATTERY_STATUS under
//! a spare battery id (energy consumed in hJ, current, voltage, remaining
//! share of the configured capacity) and four NAMED_VALUE_FLOATs — `E_kJ`
//! (this flight), `lambda`, `gamma` (the model in use) and `E_left` (kJ left
//! after the predicted remainder) — which QGroundControl and Mission
//! Planner list and can plot.

use super::Shutdown;
use super::config::{GcsSection, ReserveSection};
use super::ingest::EnergyStatus;
use super::policy::PolicyStatus;
use crate::mav::Link;
use crate::mav::dialect::{self as apm, MavMessage};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// The messages for one publication.
pub fn messages(
    gcs: &GcsSection,
    reserve: &ReserveSection,
    e: &EnergyStatus,
    p: &PolicyStatus,
    boot_ms: u32,
) -> Vec<MavMessage> {
    let capacity_kj = reserve.capacity_wh * 3.6;
    let remaining = ((1.0 - e.flight_kj / capacity_kj) * 100.0).clamp(0.0, 100.0);
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (e.battery_v * 1000.0).clamp(0.0, 65534.0) as u16;
    let battery = MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: (e.flight_kj * 10.0).round() as i32,
        temperature: i16::MAX,
        voltages,
        current_battery: (e.current_a * 100.0).clamp(-1.0, 32767.0) as i16,
        id: gcs.battery_id,
        battery_function: apm::MavBatteryFunction::MAV_BATTERY_FUNCTION_PROPULSION,
        mavtype: apm::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: remaining.round() as i8,
        time_remaining: 0,
        charge_state: apm::MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: apm::MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: apm::MavBatteryFault::empty(),
    });
    let left = p
        .reserve
        .as_ref()
        .map_or(capacity_kj - e.flight_kj, |r| r.check.left_kj - r.check.predicted_kj);
    let named = |name: &str, value: f64| {
        MavMessage::NAMED_VALUE_FLOAT(apm::NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: boot_ms,
            value: value as f32,
            name: name.into(),
        })
    };
    vec![
        battery,
        named("E_kJ", e.flight_kj),
        named("lambda", p.model.lambda_kj_per_m),
        named("gamma", p.model.gamma_kj_per_deg),
        named("E_left", left),
    ]
}

pub async fn run(
    link: Link,
    gcs: GcsSection,
    reserve: ReserveSection,
    energy: watch::Receiver<EnergyStatus>,
    policy: watch::Receiver<PolicyStatus>,
    mut shutdown: Shutdown,
) {
    let started = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / gcs.rate_hz));
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = tick.tick() => {
                if link.target().is_none() {
                    continue;
                }
                let e = energy.borrow().clone();
                let p = policy.borrow().clone();
                let boot_ms = started.elapsed().as_millis() as u32;
                for m in messages(&gcs, &reserve, &e, &p, boot_ms) {
                    if link.send(&m).await.is_err() {
                        break;
                    }
                }
            }
        }
    }
}
