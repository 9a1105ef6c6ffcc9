//! Samples in the ingest thread: the ADC's scans and the autopilot's
//! battery readings, the choice of source between them, the ADC's health,
//! zero calibration while disarmed, and the live status.

use super::*;

impl Ingest {
    pub(super) fn on_scans(&mut self, batch: &[RawScan]) {
        let latest = self.p.telemetry.borrow().battery_v.filter(|v| *v > 1.0);
        for s in batch {
            let t_us = s.t.as_micros() as u64;
            let volts = self.p.volts.at(t_us).or(latest);
            if self.flight.is_none() {
                self.calibrate(s);
            }
            let rec = self.converter.record(t_us, s.raw, s.supply_v, volts, s.marks());
            let used = self.switch.adc(rec);
            self.use_samples(used);
        }
        self.adc_health();
        if let Some(last) = batch.last() {
            self.maybe_publish(last.t.as_micros() as u64);
        }
    }

    pub(super) fn maybe_publish(&mut self, t_us: u64) {
        if t_us.saturating_sub(self.last_publish_us) >= 50_000 || self.last_publish_us > t_us {
            self.last_publish_us = t_us;
            self.publish();
        }
    }

    /// A sample of the autopilot's battery monitor.
    pub(super) fn on_battery(&mut self, t: Duration, amps: f64, volts: f64) {
        let rec = SampleRecord::autopilot(t.as_micros() as u64, amps, volts, 0);
        self.status.autopilot_samples += 1;
        match self.flight.as_mut() {
            Some(w) => w.push_autopilot(rec),
            None => {
                self.prearm_autopilot.push_back(rec);
                while self
                    .prearm_autopilot
                    .front()
                    .is_some_and(|f| f.t_us + 2 * PREARM_US < rec.t_us)
                {
                    self.prearm_autopilot.pop_front();
                }
            }
        }
        let used = self.switch.autopilot(rec);
        self.use_samples(used);
        self.maybe_publish(rec.t_us);
    }

    /// Logs samples of the source in use (or keeps them for a flight about to open).
    pub(super) fn use_samples(&mut self, used: Vec<Used>) {
        for u in used {
            self.use_sample(u);
        }
    }

    pub(super) fn use_sample(&mut self, u: Used) {
        let rec = u.sample;
        let t_us = rec.t_us;
        self.p.energy_pulse.fetch_add(1, Ordering::Relaxed);
        if self.flight.is_none() {
            self.prearm.push_back(rec);
            while self.prearm.front().is_some_and(|f| f.t_us + 2 * PREARM_US < t_us) {
                self.prearm.pop_front();
            }
            self.note_sample(&rec);
            return;
        }
        let mut rec = rec;
        if std::mem::take(&mut self.pending_gap_after_resume) {
            rec.flags |= crate::store::flag::GAP_BEFORE;
        }
        if rec.gap_before() || rec.stalled_before() {
            self.segmenter.gap(t_us);
        }
        self.segmenter.source(t_us, rec.source());
        let (id, result, kj, dropped) = {
            let Some(w) = self.flight.as_mut() else { return };
            let mut r = Ok(());
            if let Some(why) = &u.gap {
                r = w.mark_gap(t_us, why);
            }
            let r = r.and(w.push(rec));
            (w.id(), r, w.totals().energy_kj, w.dropped())
        };
        self.status.flight_kj = kj;
        self.status.dropped_samples = dropped;
        if let Err(e) = result {
            self.store_error(&format!("logging flight {id}"), e);
        }
        self.segmenter.energy(t_us, self.status.flight_kj);
        self.status.samples += 1;
        self.note_sample(&rec);
    }

    pub(super) fn note_sample(&mut self, rec: &SampleRecord) {
        self.status.last_sample_us = rec.t_us;
        self.status.current_a = rec.total_amps();
        self.status.battery_v = rec.volts();
        self.status.power_w = rec.power_w();
    }

    /// The source in use changed: the journal hears of it (at most once per
    /// [`SWITCH_LOG_EVERY`], counting what it missed), the status shows it.
    pub(super) fn on_switch(&mut self, sw: &Switch, now_us: u64) {
        self.status.source = sw.to;
        self.status.adc.switches += 1;
        self.p.energy_active.store(sw.to.is_some(), Ordering::Relaxed);
        let now = Duration::from_micros(now_us);
        let due = self.last_switch_log.is_none_or(|t| now.saturating_sub(t) >= SWITCH_LOG_EVERY);
        if due {
            let missed = std::mem::take(&mut self.unlogged_switches);
            let more = if missed > 0 {
                format!(" ({missed} more changes since the last note)")
            } else {
                String::new()
            };
            let fault = self.sampler_fault();
            match sw.to {
                Some(EnergySource::Autopilot) if sw.from.is_some() => tracing::warn!(
                    "energy from the autopilot's battery monitor: {}{}{more}",
                    sw.why,
                    fault.map(|f| format!(": {f}")).unwrap_or_default()
                ),
                Some(s) => tracing::info!("energy from {}: {}{more}", s.name(), sw.why),
                None => tracing::warn!(
                    "no energy source: {}{}{more}",
                    sw.why,
                    fault.map(|f| format!(" ({f})")).unwrap_or_default()
                ),
            }
            self.last_switch_log = Some(now);
        } else {
            self.unlogged_switches += 1;
        }
        self.adc_health();
        self.publish();
    }

    /// A read error the sampler counted, or a silent ADC, fails it for the switch.
    pub(super) fn watch_adc_faults(&mut self) {
        let Some(stats) = &self.p.sampler else { return };
        let faults =
            stats.faults.load(Ordering::Relaxed) + stats.reconnects.load(Ordering::Relaxed);
        if faults != self.faults_seen {
            self.faults_seen = faults;
            self.switch.adc_fault();
        } else if self.switch.adc_ok() && self.last_batch.elapsed() > self.adc_silence {
            self.switch.adc_fault();
        }
    }

    pub(super) fn sampler_fault(&self) -> Option<String> {
        self.p.sampler.as_ref().and_then(|s| s.report().last_fault)
    }

    /// Keeps the ADC's health up to date; the first report of a missing ADC goes to the journal.
    pub(super) fn adc_health(&mut self) {
        if self.p.scans.is_none() {
            return;
        }
        let now_s = self.p.clock.now().as_secs_f64();
        let state = match (self.switch.adc_ok(), self.switch.adc_seen()) {
            (true, _) => AdcState::Ok,
            (false, true) => AdcState::Failed,
            (false, false) => AdcState::Missing,
        };
        if state != self.status.adc.state
            || (state != AdcState::Ok && self.status.adc.reason.is_none())
        {
            if state != self.status.adc.state {
                self.status.adc.since_s = now_s;
            }
            self.status.adc.state = state;
            self.status.adc.reason =
                if state == AdcState::Ok { None } else { self.sampler_fault() };
        }
    }

    pub(super) fn calibrate(&mut self, s: &RawScan) {
        let v: [f64; 4] = std::array::from_fn(|k| self.converter.sensor_volts(s.raw[k]));
        let Some(verdict) = self.zero.push(s.t, v, s.supply_v, unix_ms()) else { return };
        match verdict {
            Ok(z) => {
                if let Err(m) = z.save(&self.p.zero_path) {
                    tracing::warn!("cannot save zero offsets: {m}");
                }
                if self.status.zero.as_ref().is_none_or(|old| old.scans == 0) {
                    let offsets_v: Vec<String> =
                        z.volts.iter().map(|v| format!("{v:.4}")).collect();
                    tracing::info!(offsets_v = %offsets_v.join(" "), "zero calibration adopted");
                }
                self.converter.set_zero(z.clone());
                self.status.zero = Some(z.clone());
                self.status.zero_error = None;
                self.zero =
                    ZeroCalibrator::new(self.p.sense.zero.clone(), self.p.sense.sensor(), Some(&z));
            }
            Err(e) => {
                if self.status.zero_error.as_deref() != Some(&e.to_string()) {
                    tracing::warn!("zero calibration refused: {e}");
                }
                self.status.zero_error = Some(e.to_string());
                self.zero = ZeroCalibrator::new(
                    self.p.sense.zero.clone(),
                    self.p.sense.sensor(),
                    self.status.zero.as_ref(),
                );
            }
        }
        self.publish();
    }
}
