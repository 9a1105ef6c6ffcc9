//! The window of legs and the refit of λ, γ after each new one (adopted
//! only by `energy::fit`'s rule), with the autopilot monitor's scale and
//! each source's scatter.

use super::*;

impl Policy {
    pub(super) async fn on_segment(&mut self, flight: u64, seg: SegmentRecord) {
        self.flight.segments += 1;
        self.vertical.learn(&seg, &self.st.model);
        self.window.push_back((flight, seg));
        let fit = &self.p.cfg.fit;
        decide::trim_window(&mut self.window, fit.window_flights, fit.window_segments);
        self.st.window_segments = self.window.len();
        let adopted = self.refit();
        let moved = decide::ratio_changed(
            self.st.plan_model,
            self.st.model,
            self.p.cfg.replan.ratio_change,
        );
        match decide::after_leg(
            adopted,
            self.p.cfg.replan.enabled,
            moved,
            self.assignment.is_some(),
        ) {
            decide::AfterLeg::Replan => {
                if let Err(e) = self.replan("refit").await {
                    tracing::warn!("replan after the refit: {e}");
                }
            }
            decide::AfterLeg::CheckReserve => self.check_reserve().await,
        }
        self.publish();
    }

    /// Fits the window; returns whether the fit was adopted. Legs the
    /// autopilot's battery monitor measured are scaled to the ADC's
    /// calibration when a flight with both told the ratio, and weighted by
    /// how much more they scatter than the ADC's when both have enough legs.
    pub(super) fn refit(&mut self) -> bool {
        let legs: Vec<&SegmentRecord> =
            self.window.iter().filter(|(_, s)| usable_for_fit(s)).map(|(_, s)| s).collect();
        let scale = self.st.autopilot_scale.factor;
        let from_autopilot = |s: &SegmentRecord| s.source == Some(EnergySource::Autopilot);
        let obs: Vec<Observation> = legs
            .iter()
            .map(|s| Observation {
                energy_kj: s.energy_kj * if from_autopilot(s) { scale } else { 1.0 },
                distance_m: s.distance_m,
                turn_deg: s.turn_deg,
            })
            .collect();
        let opts = self.p.cfg.fit.options();
        let Ok(pre) = fit(&obs, &opts) else { return false };
        let sources: Vec<bool> = legs.iter().map(|s| from_autopilot(s)).collect();
        let (noise, scatter) = source_noise(&sources, &obs, &pre);
        self.st.source_scatter = Some(scatter);
        let Ok(f) = fit_with_noise(&obs, &noise, &opts) else { return false };
        let verdict = judge(&obs, &f, &self.st.model, &opts);
        let record = FitRecord {
            unix_ms: unix_ms(),
            lambda_kj_per_m: f.lambda_kj_per_m,
            gamma_kj_per_deg: f.gamma_kj_per_deg,
            lambda_se: f.lambda_se,
            gamma_se: f.gamma_se,
            segments: f.used as u32,
            adopted: verdict.adopt,
            note: verdict.reason.clone(),
        };
        if let Err(e) = self.p.store.record_fit(&record) {
            tracing::error!("cannot record the fit: {e}");
        }
        self.st.fits += 1;
        let adopt = verdict.adopt;
        if adopt {
            let new = EnergyModel {
                lambda_kj_per_m: f.lambda_kj_per_m,
                gamma_kj_per_deg: f.gamma_kj_per_deg,
            };
            tracing::info!(
                lambda_kj_per_m = format_args!("{:.4}", new.lambda_kj_per_m),
                lambda_ci95 = format_args!("{:.4}", f.lambda_ci95),
                gamma_kj_per_deg = format_args!("{:.5}", new.gamma_kj_per_deg),
                gamma_ci95 = format_args!("{:.5}", f.gamma_ci95),
                legs = f.used,
                why = %verdict.reason,
                "fit adopted"
            );
            self.st.model = new;
            self.st.model_source = format!("fit of {} legs", f.used);
            self.st.adopted_fits += 1;
        }
        self.st.last_fit = Some(FitReport { fit: f, verdict, unix_ms: record.unix_ms });
        adopt
    }

    // ----- replan -----
}

/// Each source's relative scatter about the preliminary fit `pre` (legs
/// marked true in `from_autopilot` are the battery monitor's), and each
/// leg's noise relative to the ADC's: the monitor's scatter over the ADC's
/// when both have enough legs, else 1.
fn source_noise(
    from_autopilot: &[bool],
    obs: &[Observation],
    pre: &crate::energy::fit::Fit,
) -> (Vec<f64>, SourceScatter) {
    let scatter_of = |autopilot: bool| -> (Option<f64>, usize) {
        let rel: Vec<f64> = from_autopilot
            .iter()
            .zip(obs)
            .enumerate()
            .filter(|(i, (ap, _))| **ap == autopilot && !pre.outliers.contains(i))
            .map(|(i, (_, o))| {
                let e = pre.lambda_kj_per_m * o.distance_m + pre.gamma_kj_per_deg * o.turn_deg;
                pre.residuals[i] / e.max(1e-9)
            })
            .collect();
        let n = rel.len();
        let rms = (n >= crate::daemon::reports::SCATTER_MIN_LEGS)
            .then(|| (rel.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt());
        (rms, n)
    };
    let (adc, adc_n) = scatter_of(false);
    let (ap, ap_n) = scatter_of(true);
    let ap_noise = match (adc, ap) {
        (Some(a), Some(b)) if a > 0.0 => b / a,
        _ => 1.0,
    };
    let noise = from_autopilot.iter().map(|&ap| if ap { ap_noise } else { 1.0 }).collect();
    let scatter = SourceScatter {
        ads1115: adc,
        autopilot: ap,
        ads1115_legs: adc_n,
        autopilot_legs: ap_n,
        autopilot_weight: 1.0 / (ap_noise * ap_noise),
    };
    (noise, scatter)
}
