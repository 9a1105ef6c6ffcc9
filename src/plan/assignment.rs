//! What one drone was given to survey, as a self-contained file
//! (`drone-<k>.assignment.json`, written by `eecpp plan --out`): the grid
//! with its obstacles and geographic placement, the drone's region and home,
//! the mission altitude and speed, and the model the ground plan used. The
//! onboard daemon replans from this alone — no area file or load options to
//! keep in step with the ground station.

use crate::area::{Cell, CellId, Grid, LatLon, LocalFrame, Neighbourhood};
use crate::energy::EnergyModel;
use serde::{Deserialize, Serialize};

/// The `format` value of an assignment file.
pub const FORMAT: &str = "eecpp-assignment";
/// The newest layout this build reads and the one it writes.
pub const VERSION: u32 = 1;

/// The file as stored. Map rows use `.` free, `#` obstacle, `~` outside the area.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssignmentFile {
    pub format: String,
    pub version: u32,
    /// Drone number in the fleet (1-based).
    pub drone: usize,
    /// The area the ground plan came from (for messages).
    pub source: String,
    pub cell_m: f64,
    /// 8 or 4.
    pub neighbourhood: u8,
    /// Geographic origin of the local frame and the grid's north-west corner in it, m.
    pub origin: LatLon,
    pub west_m: f64,
    pub north_m: f64,
    pub map: Vec<String>,
    pub home: Cell,
    /// The cells this drone covers (home included when it is one of them).
    pub region: Vec<Cell>,
    pub alt_m: f64,
    pub speed_m_s: f64,
    pub model: EnergyModel,
}

/// A checked assignment, ready to plan on.
#[derive(Clone, Debug)]
pub struct Assignment {
    pub file: AssignmentFile,
    pub grid: Grid,
    pub frame: LocalFrame,
    pub home: CellId,
    pub region: Vec<CellId>,
    /// Cells the drone may fly over: its region when that is connected and
    /// holds home (it then never crosses another drone's region), else all free cells.
    pub passable: Vec<bool>,
}

/// Something wrong with an assignment file, naming the field.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{source_name}: {field}: {message}")]
pub struct AssignmentError {
    pub source_name: String,
    pub field: String,
    pub message: String,
}

impl Assignment {
    /// Builds the file for one drone of a ground plan; needs a geo-referenced grid.
    pub fn for_drone(
        grid: &Grid,
        source: &str,
        drone: usize,
        home: CellId,
        region: &[CellId],
        settings: &crate::mission::MissionSettings,
        model: EnergyModel,
    ) -> Option<AssignmentFile> {
        let frame = grid.frame()?;
        let (w, n) = grid.centre_m(0);
        let map = (0..grid.rows())
            .map(|r| {
                (0..grid.cols())
                    .map(|c| {
                        let id = r * grid.cols() + c;
                        if grid.is_free(id) {
                            '.'
                        } else if grid.is_outside(id) {
                            '~'
                        } else {
                            '#'
                        }
                    })
                    .collect()
            })
            .collect();
        Some(AssignmentFile {
            format: FORMAT.into(),
            version: VERSION,
            drone,
            source: source.into(),
            cell_m: grid.cell_m(),
            neighbourhood: match grid.neighbourhood() {
                Neighbourhood::Eight => 8,
                Neighbourhood::Four => 4,
            },
            origin: frame.origin,
            west_m: w - grid.cell_m() / 2.0,
            north_m: n + grid.cell_m() / 2.0,
            map,
            home: grid.cell(home),
            region: region.iter().map(|&c| grid.cell(c)).collect(),
            alt_m: settings.alt_m,
            speed_m_s: settings.speed_m_s,
            model,
        })
    }

    /// Parses and checks an assignment; `name` is used in messages.
    pub fn parse(name: &str, text: &str) -> Result<Assignment, AssignmentError> {
        let bad = |field: &str, message: String| AssignmentError {
            source_name: name.into(),
            field: field.into(),
            message,
        };
        let file: AssignmentFile = serde_json::from_str(text)
            .map_err(|e| bad("(file)", format!("not an eecpp assignment: {e}")))?;
        Self::check(file).map_err(|(f, m)| bad(&f, m))
    }

    fn check(file: AssignmentFile) -> Result<Assignment, (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        if file.format != FORMAT {
            return err("format", format!("'{}' is not '{FORMAT}'", file.format));
        }
        if file.version == 0 || file.version > VERSION {
            return err(
                "version",
                format!("{} is not supported: this build reads 1..={VERSION}", file.version),
            );
        }
        let (lo, hi) = crate::area::CELL_M_RANGE;
        if !(file.cell_m.is_finite() && (lo..=hi).contains(&file.cell_m)) {
            return err("cell_m", format!("{} m is not valid: use {lo} to {hi} m", file.cell_m));
        }
        let nb = match file.neighbourhood {
            8 => Neighbourhood::Eight,
            4 => Neighbourhood::Four,
            n => return err("neighbourhood", format!("{n} is not valid: use 8 or 4")),
        };
        if let Err(m) = LatLon::new(file.origin.lat, file.origin.lon) {
            return err("origin", m);
        }
        if !(file.west_m.is_finite() && file.north_m.is_finite()) {
            return err("west_m/north_m", "must be finite numbers".into());
        }
        let rows = file.map.len();
        let cols = file.map.first().map_or(0, |r| r.chars().count());
        if rows == 0 || cols == 0 {
            return err("map", "is empty".into());
        }
        let mut free = Vec::with_capacity(rows * cols);
        let mut outside = Vec::with_capacity(rows * cols);
        for (r, line) in file.map.iter().enumerate() {
            if line.chars().count() != cols {
                return err(
                    &format!("map[{r}]"),
                    format!("has {} cells; row 0 has {cols}", line.chars().count()),
                );
            }
            for (c, ch) in line.chars().enumerate() {
                match ch {
                    '.' => {
                        free.push(true);
                        outside.push(false);
                    }
                    '#' => {
                        free.push(false);
                        outside.push(false);
                    }
                    '~' => {
                        free.push(false);
                        outside.push(true);
                    }
                    other => {
                        return err(
                            &format!("map[{r}][{c}]"),
                            format!(
                                "'{other}' is not a cell: use '.' free, '#' obstacle, '~' outside"
                            ),
                        );
                    }
                }
            }
        }
        let frame = LocalFrame::new(file.origin);
        let grid = Grid::new(rows as u32, cols as u32, file.cell_m, free)
            .with_outside(outside)
            .with_neighbourhood(nb)
            .georeferenced(file.west_m, file.north_m, Some(frame));
        let home = match grid.id(file.home) {
            Some(h) if grid.is_free(h) => h,
            _ => return err("home", format!("{} is not a free cell of the map", file.home)),
        };
        let mut region = Vec::with_capacity(file.region.len());
        for (k, &c) in file.region.iter().enumerate() {
            match grid.id(c) {
                Some(id) if grid.is_free(id) => region.push(id),
                _ => {
                    return err(
                        &format!("region[{k}]"),
                        format!("{c} is not a free cell of the map"),
                    );
                }
            }
        }
        region.sort_unstable();
        region.dedup();
        if region.is_empty() {
            return err("region", "holds no cell".into());
        }
        let settings = crate::mission::MissionSettings {
            alt_m: file.alt_m,
            speed_m_s: file.speed_m_s,
            end: crate::mission::MissionEnd::Rtl,
        };
        if let Err(e) = settings.check() {
            return err("alt_m/speed_m_s", e.to_string());
        }
        if let Err(e) = EnergyModel::new(file.model.lambda_kj_per_m, file.model.gamma_kj_per_deg) {
            return err("model", e.to_string());
        }
        let problem = super::Problem::region_tour(&grid, &region, home, file.model)
            .map_err(|e| ("region".to_string(), format!("cannot be flown from home: {e}")))?;
        let passable = problem.passable.clone();
        Ok(Assignment { file, grid, frame, home, region, passable })
    }

    /// Local (east, north) metres of a position.
    pub fn local(&self, p: LatLon) -> (f64, f64) {
        self.frame.to_local(p)
    }

    /// The mission settings the ground plan used.
    pub fn settings(&self) -> crate::mission::MissionSettings {
        crate::mission::MissionSettings {
            alt_m: self.file.alt_m,
            speed_m_s: self.file.speed_m_s,
            end: crate::mission::MissionEnd::Rtl,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::parse_ascii;

    fn sample() -> (Grid, AssignmentFile) {
        let g = parse_ascii("t", "S...\n.#..\n....\n", 10.0, Neighbourhood::Eight)
            .unwrap()
            .grid
            .georeferenced(0.0, 30.0, Some(LocalFrame::new(LatLon { lat: 43.0, lon: -78.8 })));
        let region = g.free_cells();
        let f = Assignment::for_drone(
            &g,
            "t",
            1,
            0,
            &region,
            &crate::mission::MissionSettings::default(),
            EnergyModel::PAPER,
        )
        .unwrap();
        (g, f)
    }

    #[test]
    fn round_trip_keeps_the_grid() {
        let (g, f) = sample();
        let text = serde_json::to_string(&f).unwrap();
        let a = Assignment::parse("a.json", &text).unwrap();
        assert_eq!(a.grid.free_mask(), g.free_mask());
        assert_eq!(a.grid.centre_m(5), g.centre_m(5));
        assert_eq!(a.region, g.free_cells());
        assert_eq!(a.home, 0);
        assert_eq!(f.map[1], ".#..");
    }

    #[test]
    fn bad_fields_are_named() {
        let (_, f) = sample();
        let mut v = serde_json::to_value(&f).unwrap();
        v["map"][1] = ".x..".into();
        let e = Assignment::parse("a.json", &v.to_string()).unwrap_err();
        assert_eq!(e.field, "map[1][1]");
        let mut v = serde_json::to_value(&f).unwrap();
        v["home"] = serde_json::json!([1, 1]);
        let e = Assignment::parse("a.json", &v.to_string()).unwrap_err();
        assert_eq!(e.field, "home");
        assert!(e.to_string().starts_with("a.json: home:"));
        let mut v = serde_json::to_value(&f).unwrap();
        v["version"] = 9.into();
        assert_eq!(Assignment::parse("a.json", &v.to_string()).unwrap_err().field, "version");
        let mut v = serde_json::to_value(&f).unwrap();
        v["region"] = serde_json::json!([[0, 1], [7, 7]]);
        assert_eq!(Assignment::parse("a.json", &v.to_string()).unwrap_err().field, "region[1]");
        assert_eq!(Assignment::parse("a.json", "{").unwrap_err().field, "(file)");
    }
}
