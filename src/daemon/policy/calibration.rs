//! Calibration flights started through the API: the pattern mission
//! uploaded and its legs tagged for the segmenter.

use super::*;

impl Policy {
    /// Uploads a calibration flight (checked first), tells the segmenter
    /// which legs are which, and with `start` arms, switches to AUTO and
    /// starts it; otherwise the pilot starts it in AUTO.
    pub(super) async fn calibrate(
        &mut self,
        mission: crate::mission::Mission,
        table: crate::calib::LegTable,
        start: bool,
    ) -> Result<CalibrationReport, PolicyError> {
        crate::calib::check(&mission, &table).map_err(|e| {
            PolicyError::Invalid(format!("the calibration plan fails its check: {e}"))
        })?;
        let Some(target) = self.p.link.target() else {
            return Err(PolicyError::NotNow("no autopilot on the link yet".into()));
        };
        if self.telemetry().armed {
            return Err(PolicyError::NotNow(
                "the vehicle is armed: upload a calibration flight on the ground".into(),
            ));
        }
        let items = items_for(&mission, target.autopilot);
        let offset: u16 = if target.autopilot == Autopilot::ArduPilot { 1 } else { 0 };
        let mut tags = std::collections::HashMap::new();
        for l in &table.legs {
            tags.insert((l.from_item as u16 + offset, l.to_item as u16 + offset), l.tag.clone());
        }
        let pattern_legs = table.legs.iter().filter(|l| l.tag.starts_with("cal:")).count();
        upload(&self.p.link, &items, &self.tcfg)
            .await
            .map_err(|e| PolicyError::Autopilot(format!("upload failed: {e}")))?;
        self.uploaded_at = Some(Instant::now());
        self.flight.home = Some(mission.home);
        self.set_mission(items.clone(), target.autopilot);
        self.calibration_items = Some(items.clone());
        let _ = self.p.to_ingest.send(ToIngest::LegTags(Some(Arc::new(tags))));
        tracing::info!(
            "calibration flight uploaded: {} items, {pattern_legs} pattern legs",
            items.len()
        );
        let mut note = "uploaded; arm and switch to AUTO to fly it".to_string();
        if start {
            crate::mav::start::start_mission(&self.p.link, Duration::from_secs(120), &self.ccfg)
                .await
                .map_err(|e| {
                    PolicyError::Autopilot(format!("uploaded, but the start failed: {e}"))
                })?;
            note = "uploaded and started".into();
        }
        Ok(CalibrationReport { items: items.len(), pattern_legs, started: start, note })
    }

    // ----- reserve -----
}
