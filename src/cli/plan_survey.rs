//! `eecpp plan`'s survey options: the camera (built-in or custom), overlaps
//! and GSD that set the cell size and altitude, the camera triggers, the
//! battery, and the altitude reference of the missions.

use super::plan_cmd::Outcome;
use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use eecpp::area::Area;
use eecpp::energy::EnergyModel;
use eecpp::survey::{Camera, Estimate, FlightProfile, Footprint, SurveySteps, TriggerMode};

/// Survey options of `eecpp plan`.
#[derive(Args, Debug, Clone)]
pub struct SurveyArgs {
    /// A built-in camera: phantom4pro, phantom4rtk, mavic3e, a6000-16mm,
    /// rx100m2, rededge-mx, gopro-hero4-linear. The cell size then follows
    /// from the altitude and the side overlap.
    #[arg(long, value_name = "NAME")]
    pub camera: Option<String>,
    /// A custom camera's sensor size W,H in mm (with --focal and --image).
    #[arg(long, value_name = "W,H")]
    pub sensor: Option<String>,
    /// A custom camera's focal length, mm (true, not 35 mm equivalent).
    #[arg(long, value_name = "MM", allow_negative_numbers = true)]
    pub focal: Option<f64>,
    /// A custom camera's image size PX,PY in pixels.
    #[arg(long, value_name = "PX,PY")]
    pub image: Option<String>,
    /// Overlap of consecutive images along a line, percent.
    #[arg(long, value_name = "PCT", default_value_t = 75.0, allow_negative_numbers = true)]
    pub front_overlap: f64,
    /// Overlap of neighbouring lines, percent.
    #[arg(long, value_name = "PCT", default_value_t = 65.0, allow_negative_numbers = true)]
    pub side_overlap: f64,
    /// Ground sampling distance, cm per pixel: picks the altitude (instead of --alt).
    #[arg(long, value_name = "CM", allow_negative_numbers = true)]
    pub gsd: Option<f64>,
    /// Camera triggers in the missions (default with a camera: distance).
    #[arg(long, value_enum)]
    pub trigger: Option<TriggerArg>,
    /// Battery capacity per drone, Wh: battery share and batteries needed.
    #[arg(long, value_name = "WH", allow_negative_numbers = true)]
    pub battery_wh: Option<f64>,
    /// Share of the battery kept unused when counting batteries, percent.
    #[arg(long, value_name = "PCT", default_value_t = 20.0, allow_negative_numbers = true)]
    pub battery_reserve: f64,
    /// Mission altitudes above home (relative) or above mean sea level
    /// (amsl: --home-amsl plus the altitude, flat ground assumed).
    #[arg(long, value_enum, default_value_t = AltModeArg::Relative)]
    pub alt_mode: AltModeArg,
}

/// How missions trigger the camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TriggerArg {
    /// No camera commands.
    None,
    /// DO_SET_CAM_TRIGG_DIST at the trigger distance on every straight run
    /// over new cells, stopped after the last.
    Distance,
    /// A waypoint and DO_DIGICAM_CONTROL (shoot) at every cell centre.
    Cell,
}

impl From<TriggerArg> for TriggerMode {
    fn from(t: TriggerArg) -> TriggerMode {
        match t {
            TriggerArg::None => TriggerMode::None,
            TriggerArg::Distance => TriggerMode::Distance,
            TriggerArg::Cell => TriggerMode::Cell,
        }
    }
}

/// The altitude reference of mission items.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AltModeArg {
    /// Above home (MAV_FRAME_GLOBAL_RELATIVE_ALT).
    Relative,
    /// Above mean sea level (MAV_FRAME_GLOBAL): needs --home-amsl.
    Amsl,
}

/// The survey as resolved from the options: what the planner and the
/// missions use.
#[derive(Clone, Debug)]
pub struct Survey {
    pub cell_m: f64,
    pub alt_m: f64,
    pub footprint: Option<Footprint>,
    pub trigger: TriggerMode,
    /// Distance between images on a run, m (distance triggers).
    pub trigger_m: f64,
    pub profile: FlightProfile,
    /// Ground elevation AMSL added to altitudes (amsl missions).
    pub amsl_ground_m: Option<f64>,
}

fn pair<T: std::str::FromStr>(option: &str, s: &str, what: &str) -> Result<(T, T)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if let [a, b] = parts.as_slice()
        && let (Ok(a), Ok(b)) = (a.parse::<T>(), b.parse::<T>())
    {
        return Ok((a, b));
    }
    bail!("{option} {s:?} is not {what}")
}

fn camera(a: &SurveyArgs) -> Result<Option<Camera>> {
    let custom = a.sensor.is_some() || a.focal.is_some() || a.image.is_some();
    match (&a.camera, custom) {
        (Some(_), true) => {
            bail!("--camera names a built-in camera; give either it or --sensor/--focal/--image")
        }
        (Some(name), false) => Ok(Some(Camera::builtin(name)?)),
        (None, false) => Ok(None),
        (None, true) => {
            let (Some(s), Some(f), Some(i)) = (&a.sensor, a.focal, &a.image) else {
                bail!(
                    "a custom camera needs all of --sensor W,H (mm), --focal MM and --image PX,PY"
                );
            };
            let sensor = pair::<f64>("--sensor", s, "W,H in millimetres (e.g. 13.2,8.8)")?;
            let image = pair::<u32>("--image", i, "PX,PY in pixels (e.g. 5472,3648)")?;
            Ok(Some(Camera::custom("custom", sensor, f, image)?))
        }
    }
}

impl Survey {
    /// Resolves the options; `cell_m`, `alt_m` are --cell-m and --alt when given.
    pub fn resolve(
        a: &SurveyArgs,
        cell_m: Option<f64>,
        alt_m: Option<f64>,
        speed_m_s: f64,
        home_amsl: Option<f64>,
    ) -> Result<Survey> {
        let cam = camera(a)?;
        let trigger = a.trigger.map_or(
            if cam.is_some() { TriggerMode::Distance } else { TriggerMode::None },
            TriggerMode::from,
        );
        if trigger != TriggerMode::None && cam.is_none() {
            bail!("--trigger needs a camera (--camera NAME or --sensor/--focal/--image)");
        }
        let alt_m = match (a.gsd, alt_m, &cam) {
            (Some(_), Some(_), _) => {
                bail!("give --gsd or --alt, not both: --gsd sets the altitude")
            }
            (Some(_), None, None) => {
                bail!("--gsd needs a camera (--camera or --sensor/--focal/--image)")
            }
            (Some(g), None, Some(c)) if g.is_finite() && g > 0.0 => c.alt_for_gsd(g),
            (Some(g), None, Some(_)) => {
                bail!("--gsd {g} is not valid: use a positive cm per pixel (e.g. 2)")
            }
            (None, alt, _) => alt.unwrap_or(30.0),
        };
        let footprint = match cam {
            Some(c) => {
                Some(Footprint::new(c, alt_m, a.front_overlap / 100.0, a.side_overlap / 100.0)?)
            }
            None => None,
        };
        let cell_m = match (&footprint, cell_m) {
            (Some(_), Some(_)) => {
                bail!(
                    "--cell-m is set by the camera (line spacing); give the camera or --cell-m, not both"
                )
            }
            (Some(f), None) => f.cell_m(trigger == TriggerMode::Cell),
            (None, c) => c.unwrap_or(10.0),
        };
        let mut profile = FlightProfile::arducopter(alt_m, speed_m_s);
        if let Some(wh) = a.battery_wh {
            if !(wh.is_finite() && wh > 0.0 && wh <= 100_000.0) {
                bail!(
                    "--battery-wh {wh} is not valid: use the capacity in Wh, e.g. 89 (a Phantom 4's 5870 mAh × 15.2 V)"
                );
            }
            profile.battery_wh = Some(wh);
        }
        if !(a.battery_reserve.is_finite() && (0.0..=90.0).contains(&a.battery_reserve)) {
            bail!("--battery-reserve {} is not valid: use 0 to 90 %", a.battery_reserve);
        }
        profile.reserve = a.battery_reserve / 100.0;
        let amsl_ground_m = match (a.alt_mode, home_amsl) {
            (AltModeArg::Relative, _) => None,
            (AltModeArg::Amsl, Some(h)) => Some(h),
            (AltModeArg::Amsl, None) => bail!(
                "--alt-mode amsl needs --home-amsl M (the ground elevation at the launch point); terrain is taken as flat"
            ),
        };
        let trigger_m = footprint.as_ref().map_or(0.0, |f| f.trigger_m);
        Ok(Survey { cell_m, alt_m, footprint, trigger, trigger_m, profile, amsl_ground_m })
    }

    /// The camera's lines for the text output.
    pub fn describe(&self) -> Option<String> {
        let f = self.footprint.as_ref()?;
        Some(format!(
            "camera {} at {:.1} m: GSD {:.2} cm/px, image {:.1} × {:.1} m on the ground; lines every {:.1} m ({:.0} % side overlap), an image every {:.1} m ({:.0} % front) → cells of {:.1} m; triggers: {}",
            f.camera.name,
            f.alt_m,
            f.gsd_cm,
            f.across_m,
            f.along_m,
            f.line_spacing_m,
            f.side_overlap * 100.0,
            f.trigger_m,
            f.front_overlap * 100.0,
            self.cell_m,
            match self.trigger {
                TriggerMode::None => "none",
                TriggerMode::Distance => "distance (DO_SET_CAM_TRIGG_DIST per run)",
                TriggerMode::Cell => "cell (DO_DIGICAM_CONTROL per cell)",
            }
        ))
    }
}

/// One drone's mission steps and estimate.
pub struct DroneBrief {
    pub steps: SurveySteps,
    pub estimate: Estimate,
}

/// Every drone's mission steps (with the survey's triggers) and estimate.
pub(super) fn brief(
    area: &Area,
    o: &Outcome,
    survey: &Survey,
    model: &EnergyModel,
) -> Vec<DroneBrief> {
    o.drones
        .iter()
        .map(|d| {
            let steps =
                SurveySteps::new(&area.grid, &d.solution.path, survey.trigger, survey.trigger_m);
            let estimate = Estimate::new(&d.solution.stats, model, &survey.profile, steps.photos);
            DroneBrief { steps, estimate }
        })
        .collect()
}
