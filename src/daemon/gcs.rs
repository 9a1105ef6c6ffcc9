//! What the ground station sees of us: our energy as a BATTERY_STATUS under
//! a spare battery id (energy consumed in hJ, current, voltage, remaining
//! share of the configured capacity) and four NAMED_VALUE_FLOATs — `E_kJ`
//! (this flight), `lambda`, `gamma` (the model in use) and `E_left` (kJ left
//! after the predicted remainder) — which QGroundControl and Mission
//! Planner list and can plot. A change of the ADC's health (it stopped, or
//! came back) is said once as a STATUSTEXT — WARNING when it stops, INFO
//! when it returns — so the pilot hears of it where they look.

use super::Shutdown;
use super::config::{GcsSection, ReserveSection};
use super::ingest::{AdcState, EnergyStatus};
use super::reports::PolicyStatus;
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

/// The STATUSTEXT for a change of the ADC's health, if it is one to say:
/// it failed, it came back, or (once) it is missing while the autopilot's
/// battery monitor is in use.
pub fn adc_notice(before: AdcState, now: &EnergyStatus) -> Option<MavMessage> {
    let (severity, text) = match (before, now.adc.state) {
        (AdcState::Missing, AdcState::Missing)
            if now.source == Some(crate::store::EnergySource::Autopilot) =>
        {
            (
                apm::MavSeverity::MAV_SEVERITY_WARNING,
                "eecpp: no ADC, energy from power module".to_string(),
            )
        }
        (AdcState::Ok, AdcState::Failed | AdcState::Missing) => (
            apm::MavSeverity::MAV_SEVERITY_WARNING,
            match now.source {
                Some(crate::store::EnergySource::Autopilot) => {
                    "eecpp: ADC failed, energy from power module".to_string()
                }
                _ => "eecpp: ADC failed, no energy measured".to_string(),
            },
        ),
        (AdcState::Failed, AdcState::Ok) => {
            (apm::MavSeverity::MAV_SEVERITY_INFO, "eecpp: ADC back".to_string())
        }
        _ => return None,
    };
    Some(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
        severity,
        text: text.as_str().into(),
        id: 0,
        chunk_seq: 0,
    }))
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
    let mut adc = energy.borrow().adc.state;
    let mut health = energy.clone();
    // Said once each; kept until an autopilot is there to hear them.
    let mut said_missing = false;
    let mut queued: Vec<MavMessage> = Vec::new();
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            c = health.changed() => {
                if c.is_err() {
                    break;
                }
                let e = health.borrow_and_update().clone();
                let missing_now = e.adc.state == AdcState::Missing && adc == AdcState::Missing;
                if (e.adc.state != adc || (missing_now && !said_missing))
                    && let Some(m) = adc_notice(adc, &e)
                {
                    said_missing |= missing_now;
                    queued.push(m);
                }
                adc = e.adc.state;
                if link.target().is_some() {
                    for m in queued.drain(..) {
                        let _ = link.send(&m).await;
                    }
                }
            }
            _ = tick.tick() => {
                if link.target().is_none() {
                    continue;
                }
                for m in queued.drain(..) {
                    let _ = link.send(&m).await;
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
