//! Areas to survey: the cell grid with its obstacles and legal moves, the
//! local metric frame of geo-referenced areas, and the importers that turn an
//! ASCII map, a GeoJSON or KML polygon or a QGroundControl `.plan` geofence into a
//! grid. Everything here is checked on the way in: bad input is an
//! [`AreaError`] naming the file, line or feature, never a panic.

mod ascii;
mod campus;
mod dir;
mod frame;
mod geo_import;
mod grid;
mod kml_import;
mod rasterise;

pub use ascii::parse_ascii;
pub use campus::campus_map;
pub use dir::Dir;
pub use frame::{LatLon, LocalFrame};
pub use geo_import::{GeoArea, parse_geojson, parse_qgc_plan};
pub use grid::{Cell, CellId, Grid, Neighbourhood};
pub use kml_import::parse_kml;
pub use rasterise::{BoundaryRule, rasterise};

use std::path::Path;

/// An area ready to plan on: the grid plus the launch points found in the file.
#[derive(Clone, Debug)]
pub struct Area {
    pub grid: Grid,
    /// Home cells marked in the file (`S` in ASCII maps, home points in geo files), in file order.
    pub starts: Vec<CellId>,
    /// Where the area came from, for messages.
    pub source: String,
    /// The polygons of a geo area in the grid's local metres (empty for cell maps).
    pub outline: Outline,
}

/// A geo area's polygons as drawn on its briefing picture: rings of
/// (east, north) points in the grid's frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outline {
    pub area: Vec<Vec<(f64, f64)>>,
    pub obstacles: Vec<Vec<(f64, f64)>>,
}

/// Something wrong with an area file or a start position, located as
/// precisely as the input allows.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{source_name}{}: {message}", location.as_ref().map(|l| format!(":{l}")).unwrap_or_default())]
pub struct AreaError {
    /// File name (or `--start`, `--origin` for command-line values).
    pub source_name: String,
    /// Line/column or feature, when known.
    pub location: Option<String>,
    pub message: String,
}

impl AreaError {
    pub fn new(
        source: impl Into<String>,
        location: Option<String>,
        message: impl Into<String>,
    ) -> Self {
        AreaError { source_name: source.into(), location, message: message.into() }
    }
}

/// How to turn a file into cells.
#[derive(Clone, Copy, Debug)]
pub struct LoadOptions {
    /// Cell side in metres.
    pub cell_m: f64,
    pub neighbourhood: Neighbourhood,
    /// For geo areas: which boundary cells count as inside.
    pub boundary: BoundaryRule,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            cell_m: 10.0,
            neighbourhood: Neighbourhood::Eight,
            boundary: BoundaryRule::Inside,
        }
    }
}

/// Cell sides the planner accepts, metres.
pub const CELL_M_RANGE: (f64, f64) = (0.1, 1000.0);

/// An area file as read: polygons not yet cut into cells, or a cell map.
pub enum AreaFile {
    Geo { name: String, geo: GeoArea },
    Cells(Area),
}

/// Loads an area file by extension: `.geojson`/`.json` GeoJSON, `.plan`
/// QGroundControl plan (geofence), `.kml` KML, anything else an ASCII map.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Area, AreaError> {
    match read(path, opts)? {
        AreaFile::Geo { name, geo } => geo.into_area(&name, opts),
        AreaFile::Cells(area) => Ok(area),
    }
}

/// Reads an area file by extension (see [`load`]) without cutting a geo
/// area into cells yet (so that its grid can still be turned).
pub fn read(path: &Path, opts: &LoadOptions) -> Result<AreaFile, AreaError> {
    let name = path.display().to_string();
    if !(opts.cell_m.is_finite() && (CELL_M_RANGE.0..=CELL_M_RANGE.1).contains(&opts.cell_m)) {
        return Err(AreaError::new(
            "--cell-m",
            None,
            format!(
                "cell size {} m is not valid: use {} to {} m (e.g. 10)",
                opts.cell_m, CELL_M_RANGE.0, CELL_M_RANGE.1
            ),
        ));
    }
    let text = crate::limited::read_text(path, crate::limited::AREA_BYTES)
        .map_err(|e| AreaError::new(&name, None, format!("cannot read the area file: {e}")))?;
    let ext =
        path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    Ok(match ext.as_str() {
        "geojson" | "json" => AreaFile::Geo { geo: parse_geojson(&name, &text)?, name },
        "plan" => AreaFile::Geo { geo: parse_qgc_plan(&name, &text)?, name },
        "kml" => AreaFile::Geo { geo: parse_kml(&name, &text)?, name },
        _ => AreaFile::Cells(parse_ascii(&name, &text, opts.cell_m, opts.neighbourhood)?),
    })
}

impl Area {
    /// Refuses an area with no free cell or whose free cells fall apart into
    /// pieces a drone cannot fly between.
    pub fn check_connected(&self) -> Result<(), AreaError> {
        let comps = self.grid.components(self.grid.free_mask());
        match comps.len() {
            0 => Err(AreaError::new(&self.source, None, "the area has no free cell to survey")),
            1 => Ok(()),
            n => {
                let parts: Vec<String> = comps
                    .iter()
                    .take(4)
                    .map(|c| format!("{} cells around {}", c.len(), self.grid.cell(c[0])))
                    .collect();
                Err(AreaError::new(
                    &self.source,
                    None,
                    format!(
                        "the free cells form {n} separate regions that no drone can fly between \
                         ({}{}); connect them or mark the unreachable ones as obstacles",
                        parts.join("; "),
                        if n > 4 { "; …" } else { "" }
                    ),
                ))
            }
        }
    }

    /// Resolves a `ROW,COL` start given on the command line.
    pub fn start_from_rowcol(&self, spec: &str) -> Result<CellId, AreaError> {
        let bad = |m: String| AreaError::new("--start", None, m);
        let (r, c) = spec
            .split_once(',')
            .ok_or_else(|| bad(format!("'{spec}' is not ROW,COL (e.g. 0,14)")))?;
        let row: u32 = r
            .trim()
            .parse()
            .map_err(|_| bad(format!("row '{r}' in '{spec}' is not a whole number")))?;
        let col: u32 = c
            .trim()
            .parse()
            .map_err(|_| bad(format!("column '{c}' in '{spec}' is not a whole number")))?;
        self.start_cell(Cell { row, col }, "--start")
    }

    /// Checks that a start cell exists and is free.
    pub fn start_cell(&self, cell: Cell, what: &str) -> Result<CellId, AreaError> {
        let g = &self.grid;
        let id = g.id(cell).ok_or_else(|| {
            AreaError::new(
                what,
                None,
                format!(
                    "start {cell} is outside the {}×{} grid of {} (rows 0..{}, columns 0..{})",
                    g.rows(),
                    g.cols(),
                    self.source,
                    g.rows().saturating_sub(1),
                    g.cols().saturating_sub(1)
                ),
            )
        })?;
        if !g.is_free(id) {
            return Err(AreaError::new(
                what,
                None,
                format!(
                    "start {cell} is an obstacle cell in {}; a drone must launch from a free cell",
                    self.source
                ),
            ));
        }
        Ok(id)
    }

    /// Snaps a lat/lon launch point to the nearest free cell; refuses points
    /// more than one cell away from any free cell.
    pub fn start_from_latlon(&self, p: LatLon, what: &str) -> Result<CellId, AreaError> {
        let frame = self.grid.frame().ok_or_else(|| {
            AreaError::new(
                what,
                None,
                format!("{} is not geo-referenced, so a lat/lon start cannot be placed; give ROW,COL or --origin", self.source),
            )
        })?;
        let (e, n) = frame.to_local(p);
        let mut best: Option<(f64, CellId)> = None;
        for id in self.grid.free_cells() {
            let (x, y) = self.grid.centre_m(id);
            let d = (x - e).hypot(y - n);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, id));
            }
        }
        let (d, id) =
            best.ok_or_else(|| AreaError::new(&self.source, None, "the area has no free cell"))?;
        let limit = self.grid.cell_m() * std::f64::consts::SQRT_2;
        if d > limit {
            return Err(AreaError::new(
                what,
                None,
                format!(
                    "launch point {:.6},{:.6} is {d:.0} m from the nearest free cell of {}; it must lie inside the area (within {limit:.0} m of a free cell centre)",
                    p.lat, p.lon, self.source
                ),
            ));
        }
        Ok(id)
    }
}
