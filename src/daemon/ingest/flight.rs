//! A flight's life in the ingest thread: opened at arming with the samples
//! of the moments before, closed at disarm or shutdown, carried on after a
//! restart, its legs stored as the segmenter cuts them.

use super::*;

impl Ingest {
    pub(super) fn on_control(&mut self, msg: ToIngest) {
        match msg {
            ToIngest::Armed { t, model, note } => {
                if self.flight.is_some() {
                    return;
                }
                match self.p.store.begin_flight(model, &note) {
                    Ok(w) => {
                        tracing::info!(flight = w.id(), note = %note, "flight opened at arming");
                        let _ = self
                            .p
                            .out
                            .send(FromIngest::FlightOpened { id: w.id(), resumed: false });
                        self.status.flight = Some(w.id());
                        self.flight = Some(w);
                    }
                    Err(e) => self.store_error("cannot open a flight", e),
                }
                self.status.flight_kj = 0.0;
                self.status.segments = 0;
                // A new flight starts a new segmenter; labels set on the ground carry over.
                let mut fresh = Segmenter::new();
                fresh.tag = self.segmenter.tag.take();
                fresh.leg_tags = self.segmenter.leg_tags.take();
                self.segmenter = fresh;
                let start = t.saturating_sub(PREARM).as_micros() as u64;
                let early: Vec<SampleRecord> =
                    self.prearm.drain(..).filter(|s| s.t_us >= start).collect();
                let early_ap: Vec<SampleRecord> =
                    self.prearm_autopilot.drain(..).filter(|s| s.t_us >= start).collect();
                if let Some(w) = self.flight.as_mut() {
                    for s in early_ap {
                        w.push_autopilot(s);
                    }
                }
                for s in early {
                    self.use_sample(Used { sample: s, gap: None });
                }
                // The window that was filling may hold the arming moment.
                self.zero = ZeroCalibrator::new(
                    self.p.sense.zero.clone(),
                    self.p.sense.sensor(),
                    self.status.zero.as_ref(),
                );
                self.publish();
            }
            ToIngest::Disarmed { t: _, ended } => {
                self.emit_segments();
                let last = self.segmenter.finish();
                self.store_segments(last);
                self.close_flight(&ended);
            }
            ToIngest::Battery { t, amps, volts } => self.on_battery(t, amps, volts),
            ToIngest::Resume { id, gap_us } => self.resume(id, gap_us),
            ToIngest::CloseInterrupted { id, why } => {
                match self.p.store.close_interrupted(id, &why) {
                    Ok(meta) => {
                        tracing::info!(flight = id, why = %why, "flight closed");
                        let _ = self.p.out.send(FromIngest::FlightClosed { meta: Box::new(meta) });
                    }
                    Err(e) => self.store_error(&format!("closing flight {id}"), e),
                }
            }
            ToIngest::Position { t, pos, alt_m } => {
                self.segmenter.position_alt(t.as_micros() as u64, pos, alt_m)
            }
            ToIngest::MissionEnd { t } => self.segmenter.end_of_mission(t.as_micros() as u64),
            ToIngest::Reached { t, seq, pos, takeoff } => {
                self.segmenter.reached_item(t.as_micros() as u64, Some(seq), pos, takeoff);
            }
            ToIngest::LeftMission => self.segmenter.break_chain(),
            ToIngest::MissionChanged { t } => self.segmenter.mission_changed(t.as_micros() as u64),
            ToIngest::Tag(tag) => self.segmenter.tag = tag,
            ToIngest::LegTags(tags) => self.segmenter.leg_tags = tags,
            ToIngest::Shutdown { .. } => {}
        }
    }

    pub(super) fn close_flight(&mut self, why: &str) -> Option<FlightMeta> {
        let w = self.flight.take()?;
        let id = w.id();
        let out = match w.close_as(&self.p.store, Some(why)) {
            Ok(meta) => {
                let autopilot_kj = meta.autopilot_totals.map(|a| format!("{:.2}", a.energy_kj));
                let autopilot_vs_adc = meta
                    .comparison
                    .map(|c| format!("{:+.1}%", (c.ratio().unwrap_or(1.0) - 1.0) * 100.0));
                tracing::info!(
                    flight = id,
                    why,
                    energy_kj = format_args!("{:.2}", meta.totals.map_or(0.0, |t| t.energy_kj)),
                    duration_s = format_args!("{:.1}", meta.totals.map_or(0.0, |t| t.duration_s)),
                    samples = meta.totals.map_or(0, |t| t.samples),
                    autopilot_kj = autopilot_kj.as_deref().unwrap_or("-"),
                    autopilot_vs_adc = autopilot_vs_adc.as_deref().unwrap_or("-"),
                    "flight closed"
                );
                let _ = self.p.out.send(FromIngest::FlightClosed { meta: Box::new(meta.clone()) });
                Some(meta)
            }
            Err(e) => {
                // The file holds every whole frame written; the next open closes it.
                self.store_error(&format!("closing flight {id}"), e);
                None
            }
        };
        self.status.flight = None;
        self.publish();
        out
    }

    /// Carries on with a flight the previous daemon left open.
    pub(super) fn resume(&mut self, id: u64, gap_us: u64) {
        if self.flight.is_some() {
            return;
        }
        let now_us = self.p.clock.now().as_micros() as u64;
        let last = match self.p.store.last_sample_us(id) {
            Ok(l) => l.unwrap_or(0),
            Err(e) => return self.store_error(&format!("carrying on with flight {id}"), e),
        };
        // The flight's time goes on: its last sample, the gap, then ours.
        let shift = (last + gap_us) as i64 - now_us as i64;
        match self.p.store.resume_flight(id, shift) {
            Ok(mut w) => {
                let why = format!(
                    "the daemon restarted during the flight: {:.1} s without samples",
                    gap_us as f64 / 1e6
                );
                if let Err(e) = w.mark_gap(now_us, &why) {
                    self.store_error(&format!("flight {id}"), e);
                }
                tracing::info!(flight = id, why = %why, "flight resumed");
                self.status.flight_kj = w.totals().energy_kj;
                self.status.flight = Some(id);
                self.status.segments = 0;
                let mut fresh = Segmenter::new();
                fresh.tag = self.segmenter.tag.take();
                fresh.leg_tags = self.segmenter.leg_tags.take();
                // Nothing is integrated across the restart.
                fresh.gap(now_us);
                self.segmenter = fresh;
                self.flight = Some(w);
                self.pending_gap_after_resume = true;
                let _ = self.p.out.send(FromIngest::FlightOpened { id, resumed: true });
                self.publish();
            }
            Err(e) => self.store_error(&format!("carrying on with flight {id}"), e),
        }
    }

    pub(super) fn shutdown(
        &mut self,
        reply: Option<std::sync::mpsc::Sender<Option<FlightMeta>>>,
        keep_open: bool,
    ) {
        // Take what the sampler still holds, then close.
        let mut left = Vec::new();
        if let Some(rx) = &self.p.scans {
            while let Ok(batch) = rx.try_recv() {
                left.push(batch);
            }
        }
        for batch in left {
            self.on_scans(&batch);
        }
        self.emit_segments();
        let meta = if keep_open {
            if let Some(w) = self.flight.as_mut() {
                let id = w.id();
                match w.flush() {
                    Ok(()) => tracing::info!(
                        "flight {id} left open: the vehicle is flying, the next daemon carries on with it"
                    ),
                    Err(e) => self.store_error(&format!("flushing flight {id}"), e),
                }
            }
            self.flight = None;
            None
        } else {
            self.close_flight("daemon stopping")
        };
        if let Err(e) = self.p.store.flush_index() {
            self.store_error("flushing the index", e);
        }
        if let Some(r) = reply {
            let _ = r.send(meta);
        }
    }

    pub(super) fn emit_segments(&mut self) {
        let segs = self.segmenter.poll();
        self.store_segments(segs);
    }

    pub(super) fn store_segments(&mut self, segs: Vec<SegmentRecord>) {
        if segs.is_empty() {
            return;
        }
        let Some(w) = self.flight.as_mut() else { return };
        let id = w.id();
        let mut failed = None;
        for s in segs {
            if let Err(e) = w.push_segment(&s) {
                failed = Some(e);
            }
            self.status.segments += 1;
            let _ = self.p.out.send(FromIngest::Segment { flight: id, segment: s });
        }
        if let Some(e) = failed {
            self.store_error(&format!("storing segments of flight {id}"), e);
        }
    }
}
