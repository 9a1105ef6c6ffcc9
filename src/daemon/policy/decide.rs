//! The policy's decisions on plain values, apart from the task that acts on
//! them: whether the vehicle is in a state to replan, whether a leg's refit
//! calls for a replan, which legs the fit window keeps, what the energy
//! reserve does. Unit-tested without sockets, clocks or a flight.

use crate::area::LatLon;
use crate::daemon::ReserveAction;
use crate::energy::EnergyModel;
use crate::mav::{Autopilot, FlightMode, Position};
use std::collections::VecDeque;

/// What the vehicle's state says about replanning now.
#[derive(Debug, Clone)]
pub struct Readiness {
    pub armed: bool,
    pub mode: FlightMode,
    /// The daemon itself holds the vehicle in LOITER for an upload.
    pub held: bool,
    pub position: Option<Position>,
    /// Below this relative altitude the vehicle is not surveying yet.
    pub min_alt_m: f64,
    /// The autopilot of the mission the daemon knows (none: not known yet).
    pub autopilot: Option<Autopilot>,
    pub current_item: Option<u16>,
}

/// A vehicle ready to be replanned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ready {
    pub current_item: u16,
    pub at: LatLon,
    pub autopilot: Autopilot,
}

/// Whether a replan may start, or why not (the first reason that applies).
pub fn replan_readiness(r: &Readiness) -> Result<Ready, String> {
    if !r.armed {
        return Err("the vehicle is not armed".into());
    }
    if !r.mode.is_mission() && !r.held {
        return Err(format!("the vehicle is in {}, not flying its mission", r.mode));
    }
    let p = r.position.ok_or("no position from the autopilot yet")?;
    if p.rel_alt_m < r.min_alt_m {
        return Err("the vehicle is not at survey height yet".into());
    }
    let autopilot = r.autopilot.ok_or("the vehicle's mission is not known yet")?;
    let current_item = r.current_item.ok_or("the vehicle has not reported its current item")?;
    Ok(Ready { current_item, at: LatLon { lat: p.lat, lon: p.lon }, autopilot })
}

/// Whether the turn-to-distance ratio γ/λ moved by more than `threshold`
/// (relative) since the plan being flown was made — the only change that
/// alters which tour is best. No plan of ours yet: it did.
pub fn ratio_changed(planned_with: Option<EnergyModel>, now: EnergyModel, threshold: f64) -> bool {
    let Some(plan) = planned_with else { return true };
    let r0 = plan.gamma_kj_per_deg / plan.lambda_kj_per_m;
    let r1 = now.gamma_kj_per_deg / now.lambda_kj_per_m;
    ((r1 - r0) / r0).abs() > threshold
}

/// What follows a new leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterLeg {
    /// The adopted model changes the best tour: replan the rest.
    Replan,
    /// Otherwise: check that the battery still lasts.
    CheckReserve,
}

/// A replan only when the refit was adopted, replanning is on, the ratio
/// moved and there is an assignment to plan over.
pub fn after_leg(
    adopted: bool,
    replan_enabled: bool,
    ratio_moved: bool,
    has_assignment: bool,
) -> AfterLeg {
    if adopted && replan_enabled && ratio_moved && has_assignment {
        AfterLeg::Replan
    } else {
        AfterLeg::CheckReserve
    }
}

/// Keeps the legs of the newest `flights` flights, and of those the newest
/// `legs` (the window is in arrival order, tagged with the flight id).
pub fn trim_window<T>(window: &mut VecDeque<(u64, T)>, flights: usize, legs: usize) {
    let mut ids: Vec<u64> = window.iter().map(|(f, _)| *f).collect();
    ids.dedup();
    if flights > 0 && ids.len() > flights {
        let keep_from = ids[ids.len() - flights];
        window.retain(|(f, _)| *f >= keep_from);
    }
    while window.len() > legs {
        window.pop_front();
    }
}

/// What the reserve watch does when the prediction does not fit in what is
/// left: the configured action, once per flight; nothing while it fits.
pub fn reserve_action(
    fits: bool,
    already_acted: bool,
    configured: ReserveAction,
) -> Option<ReserveAction> {
    (!fits && !already_acted).then_some(configured)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flying() -> Readiness {
        Readiness {
            armed: true,
            mode: FlightMode::AUTO,
            held: false,
            position: Some(Position {
                lat: 43.0,
                lon: -78.79,
                alt_m: 230.0,
                rel_alt_m: 30.0,
                vel_ned: [5.0, 0.0, 0.0],
                time_boot_ms: 60_000,
            }),
            min_alt_m: 5.0,
            autopilot: Some(Autopilot::ArduPilot),
            current_item: Some(7),
        }
    }

    #[test]
    fn a_replan_needs_an_armed_vehicle_on_its_mission_at_height_with_its_mission_known() {
        let ready = replan_readiness(&flying()).expect("ready");
        assert_eq!(ready.current_item, 7);
        assert_eq!(ready.at, LatLon { lat: 43.0, lon: -78.79 });
        let why = |change: fn(&mut Readiness)| {
            let mut r = flying();
            change(&mut r);
            replan_readiness(&r).err().unwrap_or_default()
        };
        assert_eq!(why(|r| r.armed = false), "the vehicle is not armed");
        assert_eq!(
            why(|r| r.mode = FlightMode::LOITER),
            "the vehicle is in LOITER, not flying its mission"
        );
        // Held in LOITER by the daemon itself for an upload: still its mission.
        assert_eq!(
            why(|r| {
                r.mode = FlightMode::LOITER;
                r.held = true
            }),
            ""
        );
        assert_eq!(why(|r| r.position = None), "no position from the autopilot yet");
        assert_eq!(
            why(|r| r.position.as_mut().into_iter().for_each(|p| p.rel_alt_m = 2.0)),
            "the vehicle is not at survey height yet"
        );
        assert_eq!(why(|r| r.autopilot = None), "the vehicle's mission is not known yet");
        assert_eq!(why(|r| r.current_item = None), "the vehicle has not reported its current item");
        // PX4's mission mode counts too.
        assert_eq!(why(|r| r.mode = FlightMode::mission(Autopilot::Px4)), "");
    }

    #[test]
    fn only_an_adopted_fit_that_moves_the_ratio_replans() {
        let paper = EnergyModel { lambda_kj_per_m: 0.1164, gamma_kj_per_deg: 0.0173 };
        // Both grow 10 %: the same tour is best.
        let scaled = EnergyModel { lambda_kj_per_m: 0.12804, gamma_kj_per_deg: 0.01903 };
        assert!(!ratio_changed(Some(paper), scaled, 0.05));
        // Turns 13 % dearer relative to distance.
        let turnier = EnergyModel { lambda_kj_per_m: 0.1006, gamma_kj_per_deg: 0.01949 };
        assert!(ratio_changed(Some(paper), turnier, 0.05));
        assert!(!ratio_changed(Some(paper), turnier, 0.5));
        assert!(ratio_changed(None, paper, 0.05), "no plan of ours yet");
        assert_eq!(after_leg(true, true, true, true), AfterLeg::Replan);
        for (adopted, enabled, moved, assigned) in [
            (false, true, true, true),
            (true, false, true, true),
            (true, true, false, true),
            (true, true, true, false),
        ] {
            assert_eq!(after_leg(adopted, enabled, moved, assigned), AfterLeg::CheckReserve);
        }
    }

    #[test]
    fn the_window_keeps_the_newest_flights_then_the_newest_legs() {
        let mut w: VecDeque<(u64, usize)> =
            [(1, 0), (1, 1), (2, 2), (3, 3), (3, 4), (3, 5)].into_iter().collect();
        trim_window(&mut w, 2, 100);
        assert_eq!(w.iter().map(|x| x.1).collect::<Vec<_>>(), [2, 3, 4, 5]);
        trim_window(&mut w, 2, 3);
        assert_eq!(w.iter().map(|x| x.1).collect::<Vec<_>>(), [3, 4, 5]);
    }

    #[test]
    fn the_reserve_acts_once_and_only_when_short() {
        assert_eq!(reserve_action(true, false, ReserveAction::Rtl), None);
        assert_eq!(reserve_action(false, false, ReserveAction::Rtl), Some(ReserveAction::Rtl));
        assert_eq!(reserve_action(false, true, ReserveAction::Rtl), None, "once per flight");
        assert_eq!(
            reserve_action(false, false, ReserveAction::DropCells),
            Some(ReserveAction::DropCells)
        );
    }
}
