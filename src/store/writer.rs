//! Writing one flight: samples buffered and framed every flush interval,
//! the autopilot's series beside them, segments and gaps, cut back to the
//! last whole frame after a failed write, closed with its totals.

use super::*;

/// Appends one flight. Samples are buffered and written as one frame (then
/// fdatasync'd) every flush interval of flight time; a write that fails (a
/// full disk) is cut back to the last whole frame and retried at the next
/// flush, so the file never holds a torn frame in its middle.
pub struct FlightWriter {
    pub(super) meta: FlightMeta,
    pub(super) path: PathBuf,
    pub(super) file: File,
    pub(super) good_len: u64,
    pub(super) buf: Vec<SampleRecord>,
    pub(super) pending: Vec<u8>,
    /// The autopilot's battery samples not yet written.
    pub(super) autopilot_buf: Vec<SampleRecord>,
    pub(super) totals: Totals,
    pub(super) last_flush_us: u64,
    pub(super) flush_us: u64,
    pub(super) dropped: u64,
    /// Added to every time written (a flight carried on by a new process).
    pub(super) shift_us: i64,
    /// The newest sample time written (shifted).
    pub(super) last_written_us: u64,
}

/// Most bytes kept in memory while the disk refuses writes (≈ 9 min at 860 Hz).
const MAX_PENDING: usize = 8 << 20;

impl FlightWriter {
    /// A writer appending to `file` (of `good_len` good bytes), nothing
    /// buffered yet, totals from zero.
    pub(super) fn open(
        meta: FlightMeta,
        path: PathBuf,
        file: File,
        good_len: u64,
        flush_us: u64,
    ) -> Self {
        FlightWriter {
            meta,
            path,
            file,
            good_len,
            buf: Vec::with_capacity(1024),
            autopilot_buf: Vec::new(),
            pending: Vec::new(),
            totals: Totals::default(),
            last_flush_us: 0,
            flush_us,
            dropped: 0,
            shift_us: 0,
            last_written_us: 0,
        }
    }

    pub fn id(&self) -> u64 {
        self.meta.id
    }

    /// Totals of everything pushed so far.
    pub fn totals(&self) -> &Totals {
        &self.totals
    }

    /// Samples dropped because the disk refused them for too long.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// This process's time `t_us` as the flight's time (shifted).
    fn shifted(&self, t_us: u64) -> u64 {
        (t_us as i64).saturating_add(self.shift_us).max(0) as u64
    }

    /// Adds a sample (time-ordered); writes a batch when one is due.
    pub fn push(&mut self, mut s: SampleRecord) -> Result<(), StoreError> {
        s.t_us = self.shifted(s.t_us);
        if s.t_us < self.last_written_us && self.totals.samples > 0 {
            // Never behind the flight's time (a flight carried on after a restart).
            return Ok(());
        }
        self.last_written_us = s.t_us;
        if let Some(last) = self.buf.last()
            && (s.t_us < last.t_us || s.t_us - last.t_us > u64::from(u32::MAX))
        {
            self.flush()?;
        }
        self.totals.add(&s);
        self.buf.push(s);
        if s.t_us.saturating_sub(self.last_flush_us) >= self.flush_us || self.buf.len() >= 16_384 {
            self.last_flush_us = s.t_us;
            self.flush()?;
        }
        Ok(())
    }

    /// Adds a sample of the autopilot's battery monitor to the series kept
    /// beside the samples used (written with the next batch).
    pub fn push_autopilot(&mut self, mut s: SampleRecord) {
        s.t_us = self.shifted(s.t_us);
        if self.autopilot_buf.last().is_some_and(|l| s.t_us <= l.t_us) {
            return;
        }
        self.autopilot_buf.push(s);
    }

    /// Records a segment (written at once).
    pub fn push_segment(&mut self, seg: &SegmentRecord) -> Result<(), StoreError> {
        self.stage_samples();
        let mut seg = seg.clone();
        seg.t_start_us = self.shifted(seg.t_start_us);
        seg.t_end_us = self.shifted(seg.t_end_us);
        let json = serde_json::to_vec(&seg).map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::SEGMENT, &json, &mut self.pending);
        self.write_pending()
    }

    /// Notes a stretch without samples (sensor fault).
    pub fn mark_gap(&mut self, t_us: u64, reason: &str) -> Result<(), StoreError> {
        self.stage_samples();
        let t_us = self.shifted(t_us);
        let json = serde_json::to_vec(&GapRecord { t_us, reason: reason.to_string() })
            .map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::GAP, &json, &mut self.pending);
        self.write_pending()
    }

    fn stage_samples(&mut self) {
        if !self.buf.is_empty() {
            let mut payload = Vec::with_capacity(12 + self.buf.len() * SAMPLE_BYTES);
            record::encode_samples(&self.buf, &mut payload);
            frame::encode(kind::SAMPLES, &payload, &mut self.pending);
            self.buf.clear();
        }
        if !self.autopilot_buf.is_empty() {
            let mut payload = Vec::with_capacity(12 + self.autopilot_buf.len() * SAMPLE_BYTES);
            record::encode_samples(&self.autopilot_buf, &mut payload);
            frame::encode(kind::AUTOPILOT_SAMPLES, &payload, &mut self.pending);
            self.autopilot_buf.clear();
        }
    }

    /// Writes buffered samples and makes them durable.
    pub fn flush(&mut self) -> Result<(), StoreError> {
        self.stage_samples();
        self.write_pending()
    }

    fn write_pending(&mut self) -> Result<(), StoreError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let result = self.file.write_all(&self.pending).and_then(|_| self.file.sync_data());
        match result {
            Ok(()) => {
                self.good_len += self.pending.len() as u64;
                self.pending.clear();
                Ok(())
            }
            Err(e) => {
                // Cut any partial frame so later appends stay readable.
                let _ = self.file.set_len(self.good_len);
                if self.pending.len() > MAX_PENDING {
                    self.dropped += (self.pending.len() / SAMPLE_BYTES) as u64;
                    self.pending.clear();
                }
                Err(StoreError::Io { path: self.path.clone(), source: e })
            }
        }
    }

    /// Writes the remaining samples and the closing totals; updates the index.
    pub fn close(self, store: &Store) -> Result<FlightMeta, StoreError> {
        self.close_as(store, None)
    }

    /// [`FlightWriter::close`], saying how the flight ended. The autopilot's
    /// totals and the comparison of both sources are worked out from the
    /// file itself, as a recovery would.
    pub fn close_as(
        mut self,
        store: &Store,
        ended: Option<&str>,
    ) -> Result<FlightMeta, StoreError> {
        self.flush()?;
        let c = flightfile::read(&self.path)
            .map_err(|e| StoreError::Corrupt { path: self.path.clone(), msg: e.to_string() })?;
        let mut close = CloseRecord::from_samples(
            &c.samples,
            &c.autopilot_samples,
            unix_ms(),
            false,
            ended.map(str::to_string),
        );
        // The live integral is the one reported: the same arithmetic, one definition.
        close.totals = self.totals;
        let json = serde_json::to_vec(&close).map_err(|e| StoreError::Index(e.to_string()))?;
        frame::encode(kind::CLOSE, &json, &mut self.pending);
        self.write_pending()?;
        let mut meta = self.meta.clone();
        meta.apply_close(&close);
        meta.bytes = self.good_len;
        store.index.put_flight(&meta)?;
        store.index.flush()?;
        Ok(meta)
    }
}
