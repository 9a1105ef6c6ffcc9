//! Uploading a replanned mission to the flying vehicle: held in LOITER
//! while the items change, resumed at the anchor.

use super::*;

impl Policy {
    /// Uploads a checked continuation (tried three times). The kept items
    /// stay current on their own; only PX4, which restarts an uploaded
    /// mission, is told which item it was flying.
    #[allow(clippy::too_many_arguments)]
    pub(super) async fn upload(
        &mut self,
        a: &Assignment,
        anchor: &Anchor,
        items: Vec<MissionItem>,
        predicted: f64,
        plan_ms: f64,
        trigger: &str,
        cells: usize,
        autopilot: Autopilot,
    ) -> Result<ReplanReport, PolicyError> {
        let t0 = Instant::now();
        let current_before = self.current_item(&self.telemetry());
        let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
        let mut sent = upload(&self.p.link, &items, &self.tcfg).await;
        for attempt in 2..=3 {
            match &sent {
                Ok(_) => break,
                Err(e) => {
                    tracing::warn!(attempt, error = %e, "mission upload failed; trying again")
                }
            }
            sent = upload(&self.p.link, &items, &self.tcfg).await;
        }
        let transfer = sent.map_err(|e| PolicyError::Autopilot(format!("upload failed: {e}")))?;
        tracing::info!(
            items = transfer.items,
            retries = transfer.retries,
            duplicate_requests = transfer.duplicate_requests,
            "mission uploaded"
        );
        self.uploaded_at = Some(Instant::now());
        let current_after = self.current_item(&self.telemetry());
        if autopilot == Autopilot::Px4 && current_after.is_some_and(|c| c > anchor.seq) {
            // The vehicle flew past every kept waypoint during the upload and
            // is on a leg that was never checked: hold, let the pilot decide.
            let _ = command::set_mode_hold(&self.p.link, &self.ccfg).await;
            self.set_mission(items, autopilot);
            return Err(PolicyError::NotNow(format!(
                "the vehicle passed the anchor (item {}) during the upload; holding position (resume from the ground station)",
                anchor.seq
            )));
        }
        if autopilot == Autopilot::Px4
            && let Some(c) = current_before
        {
            command::set_current(&self.p.link, c, &self.ccfg).await.map_err(|e| {
                PolicyError::Autopilot(format!(
                    "uploaded, but setting the current item failed: {e}"
                ))
            })?;
        }
        let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
        let waypoints = items
            .iter()
            .skip(usize::from(anchor.seq))
            .filter(|i| i.command == cmd::NAV_WAYPOINT)
            .count();
        let n_items = items.len();
        self.set_mission(items, autopilot);
        self.st.plan_model = Some(self.st.model);
        let report = ReplanReport {
            trigger: trigger.into(),
            at_s: self.now_s(),
            anchor_seq: anchor.seq,
            anchor_cell: a.grid.cell(anchor.cell),
            cells,
            waypoints,
            items: n_items,
            model: self.st.model,
            predicted_kj: predicted,
            flight_kj_at: self.p.energy.borrow().flight_kj,
            plan_ms,
            upload_ms,
            dropped_cells: self.flight.dropped.len(),
        };
        self.st.replans.push(report.clone());
        Ok(report)
    }

    // ----- calibration -----
}
