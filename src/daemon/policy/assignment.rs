//! Which cells are this drone's: the assignment file (reloaded when it
//! changes, or uploaded through the API) and the calibration it was
//! planned with.

use super::*;

/// Where an assignment uploaded through the API is kept: next to the store
/// (`/var/lib/eecpp/assignment.json` for `/var/lib/eecpp/store`).
pub fn uploaded_assignment_path(store_dir: &Path) -> PathBuf {
    crate::store::beside(store_dir, "assignment.json")
}

pub(super) fn modified(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

impl Policy {
    pub(super) fn calibration_mtime(&self) -> Option<SystemTime> {
        modified(&crate::calib::applied::path_for(&self.p.cfg.store.dir))
    }

    /// `eecpp calibrate fit --apply` while the daemon runs: the new
    /// calibration becomes the planning model at once when disarmed, or at
    /// the next disarm (never in the middle of a flight).
    pub(super) fn reload_calibration_if_applied(&mut self) {
        if !self.p.cfg.model.resume || self.telemetry().armed {
            return;
        }
        let mtime = self.calibration_mtime();
        if mtime.is_none() || mtime == self.calibration_seen {
            return;
        }
        self.calibration_seen = mtime;
        let path = crate::calib::applied::path_for(&self.p.cfg.store.dir);
        match crate::calib::applied::AppliedCalibration::load(&path) {
            Ok(Some(c)) => match EnergyModel::new(c.lambda_kj_per_m, c.gamma_kj_per_deg) {
                Ok(m) => {
                    tracing::info!(
                        "calibration applied: λ = {} kJ/m, γ = {} kJ/deg (flights {:?})",
                        m.lambda_kj_per_m,
                        m.gamma_kj_per_deg,
                        c.flights
                    );
                    self.st.model = m;
                    self.st.model_source = format!("calibration of flights {:?}", c.flights);
                }
                Err(e) => tracing::warn!("{}: not used: {e}", path.display()),
            },
            Ok(None) => {}
            Err(e) => tracing::warn!("ignoring the applied calibration: {e}"),
        }
    }

    // ----- assignment -----

    /// The assignment in use: the configured file or the one uploaded
    /// through the API, whichever was written last.
    pub(super) fn assignment_path(&self) -> Option<PathBuf> {
        let configured = self.p.cfg.replan.assignment.clone();
        let uploaded = uploaded_assignment_path(&self.p.cfg.store.dir);
        match (configured, modified(&uploaded)) {
            (Some(c), Some(u)) => {
                Some(if modified(&c).is_some_and(|m| m > u) { c } else { uploaded })
            }
            (Some(c), None) => Some(c),
            (None, Some(_)) => Some(uploaded),
            (None, None) => None,
        }
    }

    pub(super) fn assignment_file_changed(&self) -> bool {
        let Some(path) = self.assignment_path() else { return false };
        let mtime = modified(&path);
        match &self.assignment_seen {
            Some((p, seen)) => mtime.is_some() && (p != &path || mtime != *seen),
            None => mtime.is_some(),
        }
    }

    pub(super) fn reload_assignment(&mut self) {
        let Some(path) = self.assignment_path() else { return };
        let mtime = modified(&path);
        // Remembered even when the file is bad, so it is not re-read every second.
        self.assignment_seen = Some((path.clone(), mtime));
        match crate::daemon::assignment_file::load(&path) {
            Ok(a) => {
                let version = self.assignment.as_ref().map_or(1, |(v, _, _)| v + 1);
                tracing::info!(
                    "assignment {}: drone {}, {} cells from {}",
                    path.display(),
                    a.file.drone,
                    a.region.len(),
                    a.file.source
                );
                self.st.assignment = Some(path.display().to_string());
                self.st.assignment_cells = a.region.len();
                let a = Arc::new(a);
                self.p.assignment.send_replace(Some((version, a.clone())));
                self.assignment = Some((version, a, mtime));
                self.flight.dropped.clear();
            }
            Err(e) => {
                tracing::error!("{e}; replanning is off until the file is fixed");
                self.st.last_replan_error = Some(e.to_string());
            }
        }
    }

    /// `POST /assignment` (the API checked the text): keeps it next to the
    /// store, switches to it and, when flying, replans the remaining cells
    /// at once.
    pub(super) async fn assign(&mut self, text: &str) -> Result<AssignReport, PolicyError> {
        let path = uploaded_assignment_path(&self.p.cfg.store.dir);
        crate::store::write_atomically(&path, text)
            .map_err(|e| PolicyError::Storage(format!("cannot keep the assignment: {e}")))?;
        let before = self.assignment.as_ref().map(|(v, _, _)| *v);
        self.reload_assignment();
        let read_it = self.assignment_seen.as_ref().is_some_and(|(p, _)| p == &path);
        let a = match &self.assignment {
            Some((v, a, _)) if read_it && Some(*v) != before => a.clone(),
            _ => {
                let why = if read_it {
                    self.st.last_replan_error.clone().unwrap_or_default()
                } else {
                    "a newer configured file wins".into()
                };
                return Err(PolicyError::Invalid(format!(
                    "{} was written but is not in use: {why}",
                    path.display()
                )));
            }
        };
        let (replan, replan_error) = if self.flying() {
            match self.replan("assignment uploaded").await {
                Ok(r) => (Some(r), None),
                Err(e) => (None, Some(e.to_string())),
            }
        } else {
            (None, None)
        };
        self.publish();
        Ok(AssignReport {
            drone: a.file.drone,
            cells: a.region.len(),
            source: a.file.source.clone(),
            path: path.display().to_string(),
            replan,
            replan_error,
        })
    }

    // ----- mission knowledge -----
}
