//! The vehicle's mission as the daemon knows it: downloaded at arming,
//! checked against MISSION_CURRENT's total, and the current item read fresh.

use super::*;

impl Policy {
    pub(super) fn set_mission(&mut self, items: Vec<MissionItem>, autopilot: Autopilot) {
        let version = self.p.mission.borrow().version + 1;
        self.st.mission_items = items.len();
        self.p.mission.send_replace(Arc::new(KnownMission {
            items,
            autopilot: Some(autopilot),
            version,
        }));
    }

    pub(super) async fn fetch_mission(&mut self) {
        let Some(target) = self.p.link.target() else { return };
        match download(&self.p.link, &self.tcfg).await {
            Ok((items, _)) => {
                if target.autopilot == Autopilot::ArduPilot
                    && let Some(h) = items.first()
                {
                    self.flight.home = Some(LatLon { lat: h.lat, lon: h.lon });
                }
                tracing::info!("mission downloaded: {} items", items.len());
                // Calibration tags belong to the calibration mission only.
                if let Some(cal) = &self.calibration_items {
                    // The same route (commands and positions); parameters
                    // come back from the vehicle in its own form.
                    let same = cal.len() == items.len()
                        && cal.iter().zip(&items).skip(1).all(|(a, b)| {
                            a.command == b.command
                                && (a.lat - b.lat).abs() < 1e-6
                                && (a.lon - b.lon).abs() < 1e-6
                                && (a.alt - b.alt).abs() < 0.1
                        });
                    if !same {
                        tracing::warn!(
                            "the vehicle flies another mission than the calibration uploaded: its legs are not tagged as calibration"
                        );
                        self.calibration_items = None;
                        let _ = self.p.to_ingest.send(ToIngest::LegTags(None));
                    }
                }
                self.set_mission(items, target.autopilot);
            }
            Err(e) => tracing::warn!("cannot download the mission: {e}"),
        }
    }

    /// The GCS may upload a new mission in flight: notice it by the item
    /// count MISSION_CURRENT implies (see [`Telemetry::mission_items`]).
    pub(super) async fn check_mission_total(&mut self) {
        let t = self.telemetry();
        let Some(count) = t.mission_items() else { return };
        // MISSION_CURRENT may still carry the old count just after our own upload.
        if self.uploaded_at.is_some_and(|u| u.elapsed() < Duration::from_secs(3)) {
            return;
        }
        let known = self.p.mission.borrow().items.len();
        if t.armed && count != known {
            tracing::info!(
                "the vehicle's mission changed ({count} items, {known} known): downloading it"
            );
            self.fetch_mission().await;
            let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
        }
    }

    /// The item being flown: the newer of MISSION_CURRENT and the
    /// progress the monitor pieced together from every REACHED.
    pub(super) fn current_item(&self, t: &Telemetry) -> Option<u16> {
        let progress = self.p.coverage.borrow().mission_next;
        match (t.mission_seq, progress) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }

    /// The item being flown, from the next MISSION_CURRENT the vehicle sends.
    pub(super) async fn fresh_current_item(&self) -> Option<u16> {
        let mut rx = self.p.link.subscribe();
        let seen = tokio::time::timeout(Duration::from_millis(1500), async {
            loop {
                match rx.recv().await {
                    Ok(inc) => {
                        if let crate::mav::dialect::MavMessage::MISSION_CURRENT(c) = inc.msg {
                            return Some(c.seq);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(_) => return None,
                }
            }
        })
        .await;
        let progress = self.p.coverage.borrow().mission_next;
        match (seen.ok().flatten(), progress) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }
}
