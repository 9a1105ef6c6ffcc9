//! Cutting a polygon area into square cells. A cell is free when it lies in
//! the area (by the chosen [`BoundaryRule`]) and touches no obstacle: a drone
//! flying between free cell centres therefore never crosses an obstacle.

use super::{AreaError, GeoArea, Grid, LoadOptions};
use geo::{BoundingRect, Contains, Coord, Intersects, Point, Polygon, Rect};

/// Which cells on the area's edge are surveyed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BoundaryRule {
    /// The whole cell square must lie inside the area: the flown path never
    /// leaves the area (safe against an enforced inclusion geofence).
    #[default]
    Inside,
    /// The cell centre must lie inside the area: edges are covered fully, and
    /// the path may leave the area polygon by up to half a cell.
    Centre,
}

impl BoundaryRule {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "inside" => Ok(BoundaryRule::Inside),
            "centre" | "center" => Ok(BoundaryRule::Centre),
            other => Err(format!("boundary rule '{other}' is not valid: use inside or centre")),
        }
    }
}

/// How far (m) a cell may poke out of the area and still count as inside.
const EDGE_TOLERANCE_M: f64 = 0.1;

/// Largest grid we agree to build; beyond this the cell size is surely a mistake.
const MAX_CELLS: f64 = 4_000_000.0;

/// Builds the grid of a geo area.
pub fn rasterise(name: &str, area: &GeoArea, opts: &LoadOptions) -> Result<Grid, AreaError> {
    let mut bbox: Option<Rect<f64>> = None;
    for p in &area.include {
        if let Some(r) = p.bounding_rect() {
            bbox = Some(match bbox {
                None => r,
                Some(b) => Rect::new(
                    Coord { x: b.min().x.min(r.min().x), y: b.min().y.min(r.min().y) },
                    Coord { x: b.max().x.max(r.max().x), y: b.max().y.max(r.max().y) },
                ),
            });
        }
    }
    let bbox = bbox.ok_or_else(|| AreaError::new(name, None, "the area polygons are empty"))?;
    let cell = opts.cell_m;
    let cols_f = (bbox.width() / cell).ceil().max(1.0);
    let rows_f = (bbox.height() / cell).ceil().max(1.0);
    if cols_f * rows_f > MAX_CELLS {
        return Err(AreaError::new(
            name,
            None,
            format!(
                "a {cell} m grid over this {:.0} m × {:.0} m area would have {:.0} cells (limit {MAX_CELLS}); use a larger --cell-m",
                bbox.width(),
                bbox.height(),
                cols_f * rows_f
            ),
        ));
    }
    let (cols, rows) = (cols_f as u32, rows_f as u32);
    let west = bbox.min().x;
    let north = bbox.min().y + rows_f * cell;
    let obstacles: Vec<(Rect<f64>, &Polygon<f64>)> =
        area.exclude.iter().filter_map(|p| p.bounding_rect().map(|r| (r, p))).collect();
    let mut free = Vec::with_capacity((rows * cols) as usize);
    let mut outside = Vec::with_capacity((rows * cols) as usize);
    for r in 0..rows {
        for c in 0..cols {
            let x0 = west + f64::from(c) * cell;
            let y1 = north - f64::from(r) * cell;
            let square = Rect::new(Coord { x: x0, y: y1 - cell }, Coord { x: x0 + cell, y: y1 });
            let sq_poly = square.to_polygon();
            let inside = match opts.boundary {
                BoundaryRule::Inside => {
                    // Shrunk by a few centimetres so that a cell on a straight
                    // edge is not lost to the projection's curvature.
                    let t = EDGE_TOLERANCE_M.min(cell / 4.0);
                    let inner = Rect::new(
                        Coord { x: x0 + t, y: y1 - cell + t },
                        Coord { x: x0 + cell - t, y: y1 - t },
                    )
                    .to_polygon();
                    area.include.iter().any(|p| p.contains(&inner))
                }
                BoundaryRule::Centre => {
                    let centre = Point::new(x0 + cell / 2.0, y1 - cell / 2.0);
                    area.include.iter().any(|p| p.contains(&centre))
                }
            };
            let blocked = inside
                && obstacles.iter().any(|(bb, p)| bb.intersects(&square) && p.intersects(&sq_poly));
            free.push(inside && !blocked);
            outside.push(!inside);
        }
    }
    Ok(Grid::new(rows, cols, cell, free)
        .with_outside(outside)
        .with_neighbourhood(opts.neighbourhood)
        .georeferenced(west, north, Some(area.frame)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{LatLon, LocalFrame};
    use geo::LineString;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon<f64> {
        Polygon::new(LineString::from(vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)]), vec![])
    }

    fn area(include: Vec<Polygon<f64>>, exclude: Vec<Polygon<f64>>) -> GeoArea {
        GeoArea {
            frame: LocalFrame::new(LatLon { lat: 0.0, lon: 0.0 }),
            include,
            exclude,
            homes: vec![],
        }
    }

    #[test]
    fn obstacle_touching_a_cell_blocks_it() {
        let a = area(vec![square(0.0, 0.0, 40.0, 30.0)], vec![square(12.0, 12.0, 18.0, 18.0)]);
        let g = rasterise("t", &a, &LoadOptions::default()).unwrap();
        assert_eq!((g.rows(), g.cols()), (3, 4));
        // The obstacle sits in the middle row, second column.
        assert!(!g.is_free(g.id(crate::area::Cell { row: 1, col: 1 }).unwrap()));
        assert_eq!(g.free_count(), 11);
    }

    #[test]
    fn boundary_rules_differ_on_a_triangle() {
        let tri =
            Polygon::new(LineString::from(vec![(0.0, 0.0), (55.0, 0.0), (0.0, 55.0)]), vec![]);
        let inside =
            rasterise("t", &area(vec![tri.clone()], vec![]), &LoadOptions::default()).unwrap();
        let centre = rasterise(
            "t",
            &area(vec![tri], vec![]),
            &LoadOptions { boundary: BoundaryRule::Centre, ..LoadOptions::default() },
        )
        .unwrap();
        assert!(inside.free_count() < centre.free_count());
        assert_eq!(inside.free_count(), 10);
        assert_eq!(centre.free_count(), 15);
    }

    #[test]
    fn absurd_cell_counts_are_refused() {
        let a = area(vec![square(0.0, 0.0, 100_000.0, 100_000.0)], vec![]);
        let e =
            rasterise("big.geojson", &a, &LoadOptions { cell_m: 1.0, ..LoadOptions::default() })
                .unwrap_err();
        assert!(e.message.contains("--cell-m"), "{e}");
    }
}
