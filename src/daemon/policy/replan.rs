//! Replanning the remaining cells with LKH-D: the situation (where the
//! vehicle is, what is left), the targets and the new plan.

use super::*;

/// Where the vehicle is, in a state to be replanned.
pub(super) struct Situation {
    /// Where the new plan starts: the kept waypoints end there.
    pub anchor: Anchor,
    /// The vehicle's position in the assignment's local frame, m.
    pub vehicle: (f64, f64),
    pub autopilot: Autopilot,
}

/// A planned, checked rest of the flight.
pub(super) struct Continuation {
    /// The whole mission to upload: the kept items, then the new path.
    pub items: Vec<MissionItem>,
    /// The energy to finish by the model, kJ.
    pub predicted_kj: f64,
    pub plan_ms: f64,
}

impl Policy {
    pub(super) fn solve_options(&self, cells: usize) -> SolveOptions {
        let r = &self.p.cfg.replan;
        SolveOptions {
            algo: Algo::Lkhd,
            lkhd: LkhdOptions {
                seed: r.seed,
                kicks: Some(((cells as f64 * r.kicks_per_cell).ceil() as usize).max(1)),
                time_limit: Some(Duration::from_millis(r.time_ms)),
                // The onboard budget is for one search on one core.
                lp_start: false,
                ..LkhdOptions::default()
            },
            dls_depth: 2,
        }
    }

    /// Where the vehicle is and what it is flying to, checked for a replan
    /// (`held`: the daemon itself has it holding position for an upload).
    pub(super) fn situation(&self, a: &Assignment, held: bool) -> Result<Situation, PolicyError> {
        let t = self.telemetry();
        let km = self.p.mission.borrow().clone();
        let ready = decide::replan_readiness(&decide::Readiness {
            armed: t.armed,
            mode: t.mode,
            held,
            position: t.position,
            min_alt_m: self.p.cfg.replan.coverage_min_alt_m,
            autopilot: km.autopilot,
            current_item: self.current_item(&t),
        })
        .map_err(PolicyError::NotNow)?;
        let vehicle = a.local(ready.at);
        let anchor = continuation::anchor(a, &km.items, ready.current_item, vehicle)
            .map_err(PolicyError::NotNow)?;
        let autopilot = ready.autopilot;
        Ok(Situation { anchor, vehicle, autopilot })
    }

    /// Plans the rest of the flight over `targets` from the anchor; returns
    /// the checked items to upload and the predicted energy to finish.
    pub(super) async fn plan(
        &self,
        a: &Arc<Assignment>,
        anchor: &Anchor,
        vehicle: (f64, f64),
        targets: Vec<CellId>,
    ) -> Result<Continuation, PolicyError> {
        let opts = self.solve_options(targets.len());
        let model = self.st.model;
        let (a2, an) = (a.clone(), anchor.clone());
        let t0 = Instant::now();
        let tg = targets.clone();
        // Start from the rest of the mission being flown: never worse than flying on.
        let items = self.p.mission.borrow().items.clone();
        let warm = continuation::remaining_path(a, &items, anchor.seq)
            .map(|path| order_along(&path, anchor.cell, &targets));
        let sol = tokio::task::spawn_blocking(move || {
            plan_remaining(&a2, &tg, an.cell, an.heading, model, &opts, warm)
        })
        .await
        .map_err(|e| PolicyError::Planner(format!("the planner stopped: {e}")))?
        .map_err(|e| PolicyError::Planner(format!("no plan: {e}")))?;
        let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t = self.telemetry();
        let armed_at = t.home.map(|h| LatLon { lat: h.lat, lon: h.lon });
        let end = continuation::ending(a, armed_at);
        if end == crate::mission::MissionEnd::Land {
            tracing::warn!(
                "RTL from the home cell to where the copter was armed would cross a cell it may not fly over: the continuation lands on the home cell"
            );
        }
        let new = continuation::mission_for(a, &items, anchor.seq, &sol.path, end);
        continuation::check(a, &items, &new, anchor, &targets).map_err(|e| {
            PolicyError::Planner(format!(
                "the new mission failed its check and was not uploaded: {e}"
            ))
        })?;
        // The energy to finish: on through the kept waypoints, then the new path.
        let mut wps: Vec<(f64, f64)> = anchor.ahead.clone();
        wps.extend(
            new.iter()
                .skip(usize::from(anchor.seq) + 1)
                .filter(|i| i.command == cmd::NAV_WAYPOINT)
                .map(|i| a.local(LatLon { lat: i.lat, lon: i.lon })),
        );
        let home_local = armed_at.map_or_else(|| a.grid.centre_m(a.home), |h| a.local(h));
        let alt = t.position.map_or(a.file.alt_m, |p| p.rel_alt_m);
        let behind = self.behind_vehicle(&items, a);
        let down = self.vertical.terms(&model).landing_kj_per_m;
        let predicted = reserve::predict_kj(&model, down, behind, vehicle, &wps, home_local, alt);
        Ok(Continuation { items: new, predicted_kj: predicted, plan_ms })
    }

    /// The waypoint behind the vehicle on its present leg (local), if known.
    pub(super) fn behind_vehicle(
        &self,
        items: &[MissionItem],
        a: &Assignment,
    ) -> Option<(f64, f64)> {
        let cur = usize::from(self.current_item(&self.telemetry())?);
        items[..cur.min(items.len())]
            .iter()
            .rev()
            .find(|i| i.command == cmd::NAV_WAYPOINT)
            .map(|i| a.local(LatLon { lat: i.lat, lon: i.lon }))
    }

    pub(super) fn targets(
        &self,
        a: &Assignment,
        anchor: &Anchor,
        vehicle: (f64, f64),
    ) -> Vec<CellId> {
        let view = self.p.coverage.borrow().clone();
        let mut cov = crate::daemon::coverage::Coverage::new(&a.grid, &a.region);
        let mut covered: Vec<bool> = if view.mask.len() == a.grid.len() {
            view.mask.to_vec()
        } else {
            vec![false; a.grid.len()]
        };
        // The kept waypoints will be flown anyway.
        let mut from = vehicle;
        for &p in &anchor.ahead {
            cov.sweep(&a.grid, from, p);
            from = p;
        }
        for (c, m) in covered.iter_mut().zip(cov.mask()) {
            *c |= *m;
        }
        remaining_cells(a, &covered)
            .into_iter()
            .filter(|c| *c != anchor.cell && !self.flight.dropped.contains(c))
            .collect()
    }

    pub(super) async fn replan(&mut self, trigger: &str) -> Result<ReplanReport, PolicyError> {
        let span = tracing::info_span!("replan", trigger);
        let result = self.replan_inner(trigger).instrument(span.clone()).await;
        let _in = span.entered();
        match &result {
            Ok(r) => {
                tracing::info!(
                    cells = r.cells,
                    from_seq = r.anchor_seq,
                    plan_ms = format_args!("{:.1}", r.plan_ms),
                    items = r.items,
                    upload_ms = format_args!("{:.0}", r.upload_ms),
                    to_finish_kj = format_args!("{:.1}", r.predicted_kj),
                    "replanned and uploaded"
                );
                self.st.last_replan_error = None;
            }
            Err(e) => {
                tracing::warn!(error = %e, "no replan");
                self.st.last_replan_error = Some(e.to_string());
            }
        }
        self.publish();
        result
    }

    /// Holds the vehicle in LOITER for an upload (the monitor is told the
    /// LOITER is ours; the heartbeat that shows it comes up to a second late).
    async fn hold_for_upload(&mut self) -> Result<(), PolicyError> {
        if let Ok(mut h) = self.p.upload_hold.lock() {
            *h = Some(Instant::now() + Duration::from_secs(5));
        }
        let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
        command::set_mode_hold(&self.p.link, &self.ccfg).await.map_err(|e| {
            PolicyError::Autopilot(format!("cannot hold position for the upload: {e}"))
        })
    }

    /// After an upload made in LOITER: AUTO again when it went through;
    /// either way the error says what the vehicle does now.
    async fn resume_after_upload(
        &mut self,
        outcome: &Result<ReplanReport, PolicyError>,
    ) -> Result<(), PolicyError> {
        if let Err(e) = outcome {
            return Err(e.clone().and_then_say(
                "the vehicle holds position in LOITER (its mission may be partly replaced): check it and resume from the ground station",
            ));
        }
        let resumed = command::set_mode_auto(&self.p.link, &self.ccfg).await;
        // The heartbeat that shows AUTO again comes up to a second late.
        if let Ok(mut h) = self.p.upload_hold.lock() {
            *h = Some(Instant::now() + Duration::from_millis(2500));
        }
        resumed.map_err(|e| {
            PolicyError::Autopilot(format!(
                "uploaded, but AUTO was refused after the upload ({e}): the vehicle holds position, switch to AUTO from the ground station"
            ))
        })
    }

    pub(super) async fn replan_inner(
        &mut self,
        trigger: &str,
    ) -> Result<ReplanReport, PolicyError> {
        let a = self.assignment.as_ref().map(|(_, a, _)| a.clone()).ok_or_else(|| {
            PolicyError::NotNow(
                "no assignment: set replan.assignment to the drone's assignment file (eecpp plan --out)"
                    .into(),
            )
        })?;
        // ArduCopter raises a CRITICAL "Auto mission changed, restarted
        // command" for every item written while it flies AUTO, whatever the
        // item: so the upload happens while it holds position in LOITER
        // (a stop of a second or so), and AUTO resumes the same waypoint.
        let mut held = false;
        let mut outcome =
            Err(PolicyError::NotNow("the vehicle kept moving past the planned start".into()));
        for _ in 0..3 {
            let Situation { anchor, vehicle, autopilot } = match self.situation(&a, held) {
                Ok(s) => s,
                Err(e) => {
                    outcome = Err(e);
                    break;
                }
            };
            let targets = self.targets(&a, &anchor, vehicle);
            let Continuation { items, predicted_kj: predicted, plan_ms } =
                match self.plan(&a, &anchor, vehicle, targets.clone()).await {
                    Ok(p) => p,
                    Err(e) => {
                        outcome = Err(e);
                        break;
                    }
                };
            if autopilot == Autopilot::ArduPilot && !held {
                if let Err(e) = self.hold_for_upload().await {
                    outcome = Err(e);
                    break;
                }
                held = true;
                // Where it stopped: if it passed the anchor meanwhile, plan again from there.
                if self.fresh_current_item().await.is_some_and(|c| c > anchor.seq) {
                    continue;
                }
            }
            outcome = self
                .upload(&a, &anchor, items, predicted, plan_ms, trigger, targets.len(), autopilot)
                .await;
            break;
        }
        if held {
            self.resume_after_upload(&outcome).await?;
        }
        let report = outcome?;
        self.check_reserve().await;
        Ok(report)
    }
}
