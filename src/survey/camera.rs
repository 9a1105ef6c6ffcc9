//! Cameras and their ground footprint: a small table of survey cameras
//! (data-sheet sensor size, focal length and image size), custom values,
//! and the arithmetic from altitude and overlaps to ground sampling
//! distance, footprint, line spacing and trigger distance.
//!
//! The image is taken in landscape with its long side across the flight
//! line (QGroundControl's default): the footprint across track is
//! `sensor_w · alt / focal`, along track `sensor_h · alt / focal`.

use serde::Serialize;

/// A camera's optics, as its data sheet gives them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Camera {
    pub name: String,
    /// Sensor width and height, mm.
    pub sensor_w_mm: f64,
    pub sensor_h_mm: f64,
    /// Focal length (true, not 35 mm equivalent), mm.
    pub focal_mm: f64,
    /// Image width and height, pixels.
    pub image_w_px: u32,
    pub image_h_px: u32,
}

/// Built-in cameras: (name, sensor W×H mm, focal mm, image W×H px), from
/// the makers' data sheets.
const TABLE: [(&str, f64, f64, f64, u32, u32); 7] = [
    ("phantom4pro", 13.2, 8.8, 8.8, 5472, 3648),
    ("phantom4rtk", 13.2, 8.8, 8.8, 5472, 3648),
    ("mavic3e", 17.3, 13.0, 12.29, 5280, 3956),
    ("a6000-16mm", 23.5, 15.6, 16.0, 6000, 4000),
    ("rx100m2", 13.2, 8.8, 10.4, 5472, 3648),
    ("rededge-mx", 4.8, 3.6, 5.4, 1280, 960),
    ("gopro-hero4-linear", 6.17, 4.55, 2.98, 4000, 3000),
];

/// Something wrong with a camera or survey setting; names the option.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{option}: {message}")]
pub struct SurveyError {
    pub option: &'static str,
    pub message: String,
}

fn err(option: &'static str, message: impl Into<String>) -> SurveyError {
    SurveyError { option, message: message.into() }
}

impl Camera {
    /// The names of the built-in cameras.
    pub fn builtin_names() -> Vec<&'static str> {
        TABLE.iter().map(|t| t.0).collect()
    }

    /// A built-in camera by name (case-insensitive).
    pub fn builtin(name: &str) -> Result<Camera, SurveyError> {
        let t = TABLE.iter().find(|t| t.0.eq_ignore_ascii_case(name)).ok_or_else(|| {
            err(
                "--camera",
                format!(
                    "no built-in camera {name:?}; use one of {} or give --sensor W,H --focal MM --image PX,PY",
                    Self::builtin_names().join(", ")
                ),
            )
        })?;
        Camera::custom(t.0, (t.1, t.2), t.3, (t.4, t.5))
    }

    /// A camera from its numbers, checked.
    pub fn custom(
        name: &str,
        sensor_mm: (f64, f64),
        focal_mm: f64,
        image_px: (u32, u32),
    ) -> Result<Camera, SurveyError> {
        let mm = |v: f64| v.is_finite() && v > 0.0 && v <= 100.0;
        if !(mm(sensor_mm.0) && mm(sensor_mm.1)) {
            return Err(err(
                "--sensor",
                format!(
                    "sensor {} × {} mm is not valid: give W,H in millimetres, each in (0, 100]",
                    sensor_mm.0, sensor_mm.1
                ),
            ));
        }
        if !(focal_mm.is_finite() && focal_mm > 0.0 && focal_mm <= 1000.0) {
            return Err(err(
                "--focal",
                format!("focal length {focal_mm} mm is not valid: use (0, 1000] mm"),
            ));
        }
        if image_px.0 == 0 || image_px.1 == 0 {
            return Err(err("--image", "the image needs at least one pixel each way: PX,PY"));
        }
        Ok(Camera {
            name: name.to_string(),
            sensor_w_mm: sensor_mm.0,
            sensor_h_mm: sensor_mm.1,
            focal_mm,
            image_w_px: image_px.0,
            image_h_px: image_px.1,
        })
    }

    /// Ground sampling distance at `alt_m`, cm per pixel (across track).
    pub fn gsd_cm(&self, alt_m: f64) -> f64 {
        self.sensor_w_mm * alt_m * 100.0 / (self.focal_mm * f64::from(self.image_w_px))
    }

    /// The altitude that gives `gsd_cm` cm per pixel, m.
    pub fn alt_for_gsd(&self, gsd_cm: f64) -> f64 {
        gsd_cm / 100.0 * self.focal_mm * f64::from(self.image_w_px) / self.sensor_w_mm
    }

    /// Footprint of one image at `alt_m`: (across track, along track), m.
    pub fn footprint_m(&self, alt_m: f64) -> (f64, f64) {
        (self.sensor_w_mm * alt_m / self.focal_mm, self.sensor_h_mm * alt_m / self.focal_mm)
    }
}

/// A survey's camera geometry: what the cells and the triggers follow from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Footprint {
    pub camera: Camera,
    pub alt_m: f64,
    pub gsd_cm: f64,
    /// One image on the ground, across and along track, m.
    pub across_m: f64,
    pub along_m: f64,
    pub front_overlap: f64,
    pub side_overlap: f64,
    /// Distance between neighbouring flight lines, m.
    pub line_spacing_m: f64,
    /// Distance between images along a line, m.
    pub trigger_m: f64,
}

impl Footprint {
    /// The footprint at `alt_m` with the overlaps given as fractions in [0, 0.95].
    pub fn new(
        camera: Camera,
        alt_m: f64,
        front_overlap: f64,
        side_overlap: f64,
    ) -> Result<Footprint, SurveyError> {
        for (option, v) in [("--front-overlap", front_overlap), ("--side-overlap", side_overlap)] {
            if !(v.is_finite() && (0.0..=0.95).contains(&v)) {
                return Err(err(option, format!("{} % is not valid: use 0 to 95 %", v * 100.0)));
            }
        }
        if !(alt_m.is_finite() && alt_m > 0.0 && alt_m <= 500.0) {
            return Err(err("--alt", format!("{alt_m} m is not valid: use 0 < alt ≤ 500 m")));
        }
        let (across_m, along_m) = camera.footprint_m(alt_m);
        Ok(Footprint {
            gsd_cm: camera.gsd_cm(alt_m),
            camera,
            alt_m,
            across_m,
            along_m,
            front_overlap,
            side_overlap,
            line_spacing_m: across_m * (1.0 - side_overlap),
            trigger_m: along_m * (1.0 - front_overlap),
        })
    }

    /// The square cell side: the line spacing, or — when every cell centre
    /// is photographed — the smaller of line spacing and trigger distance,
    /// so that both overlaps are at least those asked for. Rounded down to
    /// the centimetre (the overlaps stay at least as asked).
    pub fn cell_m(&self, one_image_per_cell: bool) -> f64 {
        let side = if one_image_per_cell {
            self.line_spacing_m.min(self.trigger_m)
        } else {
            self.line_spacing_m
        };
        ((side * 100.0 + 1e-6).floor() / 100.0).max(0.01)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_lookup_and_errors() {
        assert_eq!(Camera::builtin("Phantom4Pro").unwrap().image_w_px, 5472);
        let e = Camera::builtin("nikon").unwrap_err();
        assert_eq!(e.option, "--camera");
        assert!(e.message.contains("rededge-mx"), "{e}");
        assert_eq!(Camera::custom("c", (0.0, 1.0), 8.0, (10, 10)).unwrap_err().option, "--sensor");
        assert_eq!(Camera::custom("c", (1.0, 1.0), -8.0, (10, 10)).unwrap_err().option, "--focal");
        assert_eq!(Camera::custom("c", (1.0, 1.0), 8.0, (0, 10)).unwrap_err().option, "--image");
    }

    #[test]
    fn bad_overlaps_and_altitudes_are_refused() {
        let c = Camera::builtin("phantom4pro").unwrap();
        assert_eq!(
            Footprint::new(c.clone(), 60.0, 0.99, 0.6).unwrap_err().option,
            "--front-overlap"
        );
        assert_eq!(
            Footprint::new(c.clone(), 60.0, 0.7, -0.1).unwrap_err().option,
            "--side-overlap"
        );
        assert_eq!(Footprint::new(c, 0.0, 0.7, 0.6).unwrap_err().option, "--alt");
    }

    #[test]
    fn gsd_and_altitude_invert_each_other() {
        for name in Camera::builtin_names() {
            let c = Camera::builtin(name).unwrap();
            assert!((c.alt_for_gsd(c.gsd_cm(73.0)) - 73.0).abs() < 1e-9, "{name}");
        }
    }
}
