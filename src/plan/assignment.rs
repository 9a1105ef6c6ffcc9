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
    /// The grid's axes, degrees anticlockwise from east/north (0: not rotated,
    /// and then not written, so older daemons read the file).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rotation_deg: f64,
    pub west_m: f64,
    pub north_m: f64,
    pub map: Vec<String>,
    pub home: Cell,
    /// The cells this drone covers (home included when it is one of them).
    pub region: Vec<Cell>,
    pub alt_m: f64,
    pub speed_m_s: f64,
    pub model: EnergyModel,
    /// Camera triggers of the ground plan's mission, kept by onboard replans
    /// (absent: none; daemons older than this field refuse such files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<crate::survey::CameraTrigger>,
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
            rotation_deg: frame.rotation_deg,
            west_m: w - grid.cell_m() / 2.0,
            north_m: n + grid.cell_m() / 2.0,
            map,
            home: grid.cell(home),
            region: region.iter().map(|&c| grid.cell(c)).collect(),
            alt_m: settings.alt_m,
            speed_m_s: settings.speed_m_s,
            model,
            camera: None,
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

    fn check(file: AssignmentFile) -> Result<Assignment, Bad> {
        let nb = check_header(&file)?;
        let map = parse_map(&file.map)?;
        let frame = LocalFrame::rotated(file.origin, file.rotation_deg);
        let grid = Grid::new(map.rows as u32, map.cols as u32, file.cell_m, map.free)
            .with_outside(map.outside)
            .with_neighbourhood(nb)
            .georeferenced(file.west_m, file.north_m, Some(frame));
        let (home, region) = home_and_region(&grid, &file)?;
        check_flight(&file)?;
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

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// A bad field of an assignment file: (field, what is wrong).
type Bad = (String, String);

fn bad<T>(field: &str, message: String) -> Result<T, Bad> {
    Err((field.to_string(), message))
}

/// The format, version, cell size, neighbourhood, origin and offsets.
fn check_header(file: &AssignmentFile) -> Result<Neighbourhood, Bad> {
    if file.format != FORMAT {
        return bad("format", format!("'{}' is not '{FORMAT}'", file.format));
    }
    if file.version == 0 || file.version > VERSION {
        return bad(
            "version",
            format!("{} is not supported: this build reads 1..={VERSION}", file.version),
        );
    }
    let (lo, hi) = crate::area::CELL_M_RANGE;
    if !(file.cell_m.is_finite() && (lo..=hi).contains(&file.cell_m)) {
        return bad("cell_m", format!("{} m is not valid: use {lo} to {hi} m", file.cell_m));
    }
    let nb = match file.neighbourhood {
        8 => Neighbourhood::Eight,
        4 => Neighbourhood::Four,
        n => return bad("neighbourhood", format!("{n} is not valid: use 8 or 4")),
    };
    if let Err(m) = LatLon::new(file.origin.lat, file.origin.lon) {
        return bad("origin", m);
    }
    if !(file.west_m.is_finite() && file.north_m.is_finite()) {
        return bad("west_m/north_m", "must be finite numbers".into());
    }
    if !(file.rotation_deg.is_finite() && file.rotation_deg.abs() <= 180.0) {
        return bad(
            "rotation_deg",
            format!("{} is not valid: use -180 to 180 degrees", file.rotation_deg),
        );
    }
    Ok(nb)
}

/// The map's cells, row by row: free, and outside the area.
struct MapCells {
    rows: usize,
    cols: usize,
    free: Vec<bool>,
    outside: Vec<bool>,
}

fn parse_map(map: &[String]) -> Result<MapCells, Bad> {
    let rows = map.len();
    let cols = map.first().map_or(0, |r| r.chars().count());
    if rows == 0 || cols == 0 {
        return bad("map", "is empty".into());
    }
    let mut free = Vec::with_capacity(rows * cols);
    let mut outside = Vec::with_capacity(rows * cols);
    for (r, line) in map.iter().enumerate() {
        if line.chars().count() != cols {
            return bad(
                &format!("map[{r}]"),
                format!("has {} cells; row 0 has {cols}", line.chars().count()),
            );
        }
        for (c, ch) in line.chars().enumerate() {
            let (f, o) = match ch {
                '.' => (true, false),
                '#' => (false, false),
                '~' => (false, true),
                other => {
                    return bad(
                        &format!("map[{r}][{c}]"),
                        format!("'{other}' is not a cell: use '.' free, '#' obstacle, '~' outside"),
                    );
                }
            };
            free.push(f);
            outside.push(o);
        }
    }
    Ok(MapCells { rows, cols, free, outside })
}

/// The home cell and the region (sorted, without repeats), every one a free cell.
fn home_and_region(grid: &Grid, file: &AssignmentFile) -> Result<(CellId, Vec<CellId>), Bad> {
    let home = match grid.id(file.home) {
        Some(h) if grid.is_free(h) => h,
        _ => return bad("home", format!("{} is not a free cell of the map", file.home)),
    };
    let mut region = Vec::with_capacity(file.region.len());
    for (k, &c) in file.region.iter().enumerate() {
        match grid.id(c) {
            Some(id) if grid.is_free(id) => region.push(id),
            _ => {
                return bad(&format!("region[{k}]"), format!("{c} is not a free cell of the map"));
            }
        }
    }
    region.sort_unstable();
    region.dedup();
    if region.is_empty() {
        return bad("region", "holds no cell".into());
    }
    Ok((home, region))
}

/// The altitude, speed and energy model the drone flies with.
fn check_flight(file: &AssignmentFile) -> Result<(), Bad> {
    let settings = crate::mission::MissionSettings {
        alt_m: file.alt_m,
        speed_m_s: file.speed_m_s,
        end: crate::mission::MissionEnd::Rtl,
    };
    if let Err(e) = settings.check() {
        return bad("alt_m/speed_m_s", e.to_string());
    }
    if let Err(e) = EnergyModel::new(file.model.lambda_kj_per_m, file.model.gamma_kj_per_deg) {
        return bad("model", e.to_string());
    }
    if let Some(c) = file.camera
        && c.mode == crate::survey::TriggerMode::Distance
        && !(c.distance_m.is_finite() && c.distance_m > 0.0 && c.distance_m <= 10_000.0)
    {
        return bad(
            "camera.distance_m",
            format!("{} m is not a trigger distance: use 0 < distance ≤ 10000 m", c.distance_m),
        );
    }
    Ok(())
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
