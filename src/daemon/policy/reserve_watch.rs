//! The battery reserve: after every leg, will the energy left finish the
//! plan? If not, drop the farthest cells or return home.

use super::*;

impl Policy {
    /// Model energy to finish the mission as it stands, from the vehicle's position.
    pub(super) fn predict_current(&self) -> Option<f64> {
        let t = self.telemetry();
        let p = t.position?;
        let home = self.flight.home?;
        let frame = crate::area::LocalFrame::new(home);
        let km = self.p.mission.borrow().clone();
        let cur = usize::from(self.current_item(&t)?);
        let local = |i: &MissionItem| frame.to_local(LatLon { lat: i.lat, lon: i.lon });
        let wps: Vec<(f64, f64)> = km
            .items
            .iter()
            .skip(cur)
            .filter(|i| i.command == cmd::NAV_WAYPOINT)
            .map(local)
            .collect();
        let behind = km.items[..cur.min(km.items.len())]
            .iter()
            .rev()
            .find(|i| i.command == cmd::NAV_WAYPOINT)
            .map(local);
        let vehicle = frame.to_local(LatLon { lat: p.lat, lon: p.lon });
        let down = self.vertical.terms(&self.st.model).landing_kj_per_m;
        Some(reserve::predict_kj(
            &self.st.model,
            down,
            behind,
            vehicle,
            &wps,
            (0.0, 0.0),
            p.rel_alt_m,
        ))
    }

    pub(super) fn reserve_check(&self, predicted: f64) -> ReserveCheck {
        let r = &self.p.cfg.reserve;
        let pct = if r.use_autopilot_remaining {
            self.telemetry().battery_remaining_pct.map(f64::from)
        } else {
            None
        };
        reserve::check(r.capacity_wh, r.margin, self.p.energy.borrow().flight_kj, pct, predicted)
    }

    pub(super) async fn check_reserve(&mut self) {
        if !self.p.cfg.reserve.enabled || !self.flying() {
            return;
        }
        let Some(predicted) = self.predict_current() else { return };
        let check = self.reserve_check(predicted);
        let mut report = ReserveReport { check, action: None, at_s: self.now_s() };
        if let Some(configured) =
            decide::reserve_action(check.ok, self.flight.reserve_acted, self.p.cfg.reserve.action)
        {
            self.flight.reserve_acted = true;
            tracing::warn!(
                "energy reserve: {:.1} kJ needed + {:.1} kJ reserve > {:.1} kJ left",
                check.predicted_kj,
                check.reserve_kj,
                check.left_kj
            );
            let action = match configured {
                ReserveAction::Warn => "warned only".to_string(),
                ReserveAction::Rtl => self.rtl().await,
                ReserveAction::DropCells => match self.drop_cells().await {
                    Ok(msg) => msg,
                    Err(e) => format!("{e}; {}", self.rtl().await),
                },
            };
            tracing::warn!("energy reserve: {action}");
            report.action = Some(action);
        }
        self.st.reserve = Some(report);
    }

    pub(super) async fn rtl(&mut self) -> String {
        match command::return_to_launch(&self.p.link, &self.ccfg).await {
            Ok(()) => "commanded return to launch".into(),
            Err(e) => format!("return to launch failed: {e}"),
        }
    }

    /// Drops the cells farthest from home until the rest fits the reserve.
    pub(super) async fn drop_cells(&mut self) -> Result<String, PolicyError> {
        let a = self
            .assignment
            .as_ref()
            .map(|(_, a, _)| a.clone())
            .ok_or_else(|| PolicyError::NotNow("no assignment to drop cells from".into()))?;
        let replan::Situation { anchor, vehicle, autopilot } = self.situation(&a, false)?;
        let mut targets = self.targets(&a, &anchor, vehicle);
        let home = a.grid.centre_m(a.home);
        targets.sort_by(|&x, &y| {
            let d = |c: CellId| {
                let p = a.grid.centre_m(c);
                (p.0 - home.0).hypot(p.1 - home.1)
            };
            d(y).total_cmp(&d(x))
        });
        let n = targets.len();
        let fits = |pred: f64, s: &Self| s.reserve_check(pred).ok;
        // Dropping all of them: straight home from the anchor.
        let all = self.plan(&a, &anchor, vehicle, Vec::new()).await?;
        let (m_all, p_all) = (all.items, all.predicted_kj);
        if !fits(p_all, self) {
            return Err(PolicyError::Planner(
                "even flying straight home does not keep the reserve".into(),
            ));
        }
        // Binary search for the fewest cells to drop.
        let (mut lo, mut hi) = (0usize, n);
        let mut best = (m_all, p_all, n);
        while lo + 1 < hi {
            let mid = (lo + hi) / 2;
            let keep = targets[mid..].to_vec();
            match self.plan(&a, &anchor, vehicle, keep).await {
                Ok(c) if fits(c.predicted_kj, self) => {
                    best = (c.items, c.predicted_kj, mid);
                    hi = mid;
                }
                _ => lo = mid,
            }
        }
        let (m, predicted, dropped) = best;
        self.flight.dropped.extend_from_slice(&targets[..dropped]);
        let r =
            self.upload(&a, &anchor, m, predicted, 0.0, "reserve", n - dropped, autopilot).await?;
        Ok(format!(
            "dropped {dropped} of {n} remaining cells (farthest from home); {} cells left, {:.1} kJ to finish",
            r.cells, r.predicted_kj
        ))
    }
}
