//! A flight's life as the policy sees it: telemetry edges, the flight
//! opened and closed by ingest, its state kept for a restart, and the
//! prediction it is judged against.

use super::*;

impl Policy {
    pub(super) async fn on_telemetry(&mut self, t: &Telemetry) {
        if t.armed && !self.was_armed && self.p.resume.is_some() {
            // Armed already when this daemon started: a flight the last one
            // left open, about to be carried on (or closed); nothing to reset.
            self.was_armed = true;
            self.fetch_mission().await;
        } else if t.armed && !self.was_armed {
            self.was_armed = true;
            let home = t.position.map(|p| LatLon { lat: p.lat, lon: p.lon });
            self.flight = ThisFlight { home, ..ThisFlight::default() };
            self.st.replans.clear();
            self.st.reserve = None;
            self.st.plan_model = Some(self.st.model);
            self.fetch_mission().await;
            self.st.predicted_flight_kj = self.predict_flight();
            if let Some(p) = self.st.predicted_flight_kj {
                tracing::info!(
                    "flight predicted at take-off: {p:.2} kJ (λ = {:.4} kJ/m, γ = {:.5} kJ/deg, take-off {:.3} kJ/m, landing {:.3} kJ/m)",
                    self.st.model.lambda_kj_per_m,
                    self.st.model.gamma_kj_per_deg,
                    self.vertical.terms(&self.st.model).climb_kj_per_m,
                    self.vertical.terms(&self.st.model).landing_kj_per_m
                );
            }
            self.publish();
        } else if !t.armed && self.was_armed {
            self.was_armed = false;
        }
    }

    pub(super) fn on_flight_opened(&mut self, id: u64, resumed: bool) {
        self.st.flight = Some(id);
        self.flight.segments = 0;
        let kept = self.p.resume.take();
        if resumed && let Some(s) = kept.filter(|s| s.flight == id) {
            self.was_armed = true;
            tracing::info!(
                "flight {id} goes on: {} cells covered, {} replans, {} cells dropped before the restart",
                s.covered.len(),
                s.replans.len(),
                s.dropped.len()
            );
            self.st.replans = s.replans;
            self.st.plan_model = s.plan_model.or(self.st.plan_model);
            self.flight = ThisFlight {
                home: s.home.or(self.flight.home),
                dropped: s.dropped,
                reserve_acted: s.reserve_acted,
                segments: s.segments,
            };
        }
        self.publish();
    }

    /// Keeps what this daemon knows of the open flight next to the store,
    /// while the vehicle flies; forgets it otherwise.
    pub(super) fn keep_flight_state(&mut self) {
        let path = crate::daemon::resume::path_for(&self.p.cfg.store.dir);
        let t = self.telemetry();
        let energy = self.p.energy.borrow().clone();
        let (Some(flight), Some(target), Some(boot_ms)) = (energy.flight, t.target, t.boot_ms)
        else {
            return;
        };
        if !t.armed {
            return;
        }
        let view = self.p.coverage.borrow().clone();
        let state = crate::daemon::resume::FlightState {
            flight,
            system: target.system,
            boot_ms,
            last_sample_us: energy.last_sample_us,
            covered: (0..view.mask.len() as u32).filter(|&c| view.mask[c as usize]).collect(),
            mission_next: view.mission_next,
            replans: self.st.replans.clone(),
            dropped: self.flight.dropped.clone(),
            plan_model: self.st.plan_model,
            home: self.flight.home,
            reserve_acted: self.flight.reserve_acted,
            segments: self.flight.segments,
        };
        if let Err(e) = state.save(&path) {
            tracing::warn!("cannot keep the flight's state for a restart: {e}");
        }
        self.state_saved = Some(Instant::now());
    }

    /// The whole mission's energy from the ground, by the model: the climb
    /// to the take-off height, the waypoints in order from where the
    /// vehicle armed, back there for an RTL, and the landing.
    pub(super) fn predict_flight(&self) -> Option<f64> {
        let t = self.telemetry();
        let armed_at = t
            .home
            .map(|h| LatLon { lat: h.lat, lon: h.lon })
            .or(t.position.map(|p| LatLon { lat: p.lat, lon: p.lon }))?;
        let frame = crate::area::LocalFrame::new(armed_at);
        let km = self.p.mission.borrow().clone();
        let first = usize::from(km.autopilot != Some(Autopilot::Px4));
        let items = km.items.get(first..)?;
        let local = |i: &MissionItem| frame.to_local(LatLon { lat: i.lat, lon: i.lon });
        let climb = items.iter().find(|i| i.command == cmd::NAV_TAKEOFF).map(|i| i.alt)?;
        let wps: Vec<(f64, f64)> =
            items.iter().filter(|i| i.command == cmd::NAV_WAYPOINT).map(local).collect();
        let last_alt = items
            .iter()
            .rev()
            .find(|i| matches!(i.command, cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF))
            .map_or(climb, |i| i.alt);
        let end = match items.iter().rev().find(|i| crate::mav::progress::is_nav(i.command)) {
            Some(i) if i.command == cmd::NAV_LAND => local(i),
            _ => (0.0, 0.0),
        };
        let terms = self.vertical.terms(&self.st.model);
        Some(reserve::predict_flight_kj(
            &self.st.model,
            &terms,
            (0.0, 0.0),
            &wps,
            end,
            climb,
            last_alt,
        ))
    }

    pub(super) fn on_flight_closed(&mut self, meta: &FlightMeta) {
        if let Some(scale) = AutopilotScale::from_flight(meta) {
            tracing::info!("{}", scale.note);
            self.st.autopilot_scale = scale;
        }
        let energy = meta.totals.map_or(0.0, |t| t.energy_kj);
        let last = self.st.replans.last();
        let predicted = last.map(|r| r.predicted_kj);
        let logged = last.map(|r| energy - r.flight_kj_at);
        let error = match (predicted, logged) {
            (Some(p), Some(l)) if l > 0.0 => Some((l - p) / l),
            _ => None,
        };
        let report = FlightReport {
            id: meta.id,
            energy_kj: energy,
            segments: self.flight.segments,
            replans: self.st.replans.len(),
            predicted_remainder_kj: predicted,
            logged_remainder_kj: logged,
            prediction_error: error,
            dropped_cells: self.st.dropped_cells.clone(),
            covered_cells: self.p.coverage.borrow().count,
            predicted_flight_kj: self.st.predicted_flight_kj,
            flight_prediction_error: self
                .st
                .predicted_flight_kj
                .filter(|_| energy > 0.0)
                .map(|p| (energy - p) / energy),
            ended: meta.ended.clone(),
        };
        if let (Some(p), Some(e)) = (report.predicted_flight_kj, report.flight_prediction_error) {
            tracing::info!(
                "flight {}: predicted {p:.2} kJ at take-off, {energy:.2} kJ logged ({:+.1} %)",
                meta.id,
                e * 100.0
            );
        }
        if let Some(e) = error {
            tracing::info!(
                "flight {}: the last plan predicted {:.2} kJ for the rest of the flight, {:.2} kJ were logged ({:+.1} %)",
                meta.id,
                predicted.unwrap_or(0.0),
                logged.unwrap_or(0.0),
                e * 100.0
            );
        }
        self.st.last_flight = Some(report);
        self.st.flight = None;
        if self.calibration_items.take().is_some() {
            // The calibration flight is over: its tags are not the next flight's.
            let _ = self.p.to_ingest.send(ToIngest::LegTags(None));
        }
        crate::daemon::resume::forget(&crate::daemon::resume::path_for(&self.p.cfg.store.dir));
        self.publish();
    }

    // ----- refit -----
}
