//! Briefing pictures: an SVG of the area with obstacles, each drone's region
//! in its own colour, its path with direction arrows, the launch points, a
//! north arrow, a scale bar and a legend with each drone's energy. Drawn with
//! the `svg` crate.

use crate::area::{CellId, Grid};
use svg::Document;
use svg::node::element::{Circle, Group, Line, Polygon, Polyline, Rectangle, Text};

/// One drone as drawn.
pub struct DroneLayer<'a> {
    pub region: &'a [CellId],
    pub path: &'a [CellId],
    pub home: CellId,
    /// Legend text after "Drone k".
    pub legend: String,
}

/// Distinct, print-safe colours (dark variant for paths, light for regions).
const PALETTE: [(&str, &str); 12] = [
    ("#1f77b4", "#aec7e8"),
    ("#d62728", "#ff9896"),
    ("#2ca02c", "#98df8a"),
    ("#9467bd", "#c5b0d5"),
    ("#ff7f0e", "#ffbb78"),
    ("#8c564b", "#c49c94"),
    ("#e377c2", "#f7b6d2"),
    ("#17becf", "#9edae5"),
    ("#7f7f00", "#dbdb8d"),
    ("#393b79", "#9c9ede"),
    ("#637939", "#cedb9c"),
    ("#843c39", "#e7969c"),
];

fn colour(k: usize) -> (&'static str, &'static str) {
    PALETTE[k % PALETTE.len()]
}

/// Where things go on the page: the cell size in pixels, the map's corner
/// and size, the legend's column and the page size.
struct Layout {
    s: f64,
    left: f64,
    top: f64,
    map_w: f64,
    map_h: f64,
    legend_x: f64,
    width: f64,
    height: f64,
}

impl Layout {
    fn new(grid: &Grid, legend_lines: usize) -> Self {
        let (rows, cols) = (f64::from(grid.rows()), f64::from(grid.cols()));
        let s = (760.0 / cols.max(rows)).clamp(4.0, 32.0);
        let (left, top) = (20.0, 56.0);
        let (map_w, map_h) = (cols * s, rows * s);
        let legend_x = left + map_w + 30.0;
        let width = legend_x + 430.0;
        let height = (top + map_h + 60.0).max(top + 30.0 + 22.0 * (legend_lines as f64 + 2.0));
        Layout { s, left, top, map_w, map_h, legend_x, width, height }
    }

    /// A cell's centre on the page.
    fn centre(&self, grid: &Grid, c: CellId) -> (f64, f64) {
        let cell = grid.cell(c);
        (
            self.left + (f64::from(cell.col) + 0.5) * self.s,
            self.top + (f64::from(cell.row) + 0.5) * self.s,
        )
    }
}

/// Draws a plan. `title` heads the picture, `footer` sits under the legend.
pub fn plan_svg(grid: &Grid, title: &str, drones: &[DroneLayer], footer: &[String]) -> Document {
    let at = Layout::new(grid, drones.len() + footer.len());
    let mut doc = Document::new()
        .set("viewBox", (0, 0, at.width.ceil(), at.height.ceil()))
        .set("width", at.width.ceil())
        .set("height", at.height.ceil())
        .set("font-family", "DejaVu Sans, Helvetica, Arial, sans-serif");
    doc = doc.add(Rectangle::new().set("width", "100%").set("height", "100%").set("fill", "white"));
    doc = doc.add(
        Text::new(title)
            .set("x", at.left)
            .set("y", 30)
            .set("font-size", 18)
            .set("font-weight", "bold"),
    );
    doc = doc.add(cells(grid, &at, &owners(grid, drones)));
    for (k, d) in drones.iter().enumerate() {
        doc = doc.add(path(grid, &at, d.path, colour(k).0));
    }
    for (k, d) in drones.iter().enumerate() {
        doc = doc.add(launch_point(at.centre(grid, d.home), at.s, k));
    }
    let rotation = grid.frame().map_or(0.0, |f| f.rotation_deg);
    doc = doc.add(north_arrow(&at, rotation)).add(scale_bar(grid, &at));
    legend(doc, &at, drones, footer)
}

/// Which drone's region each cell is in (`usize::MAX` for none).
fn owners(grid: &Grid, drones: &[DroneLayer]) -> Vec<usize> {
    let mut owner = vec![usize::MAX; grid.len()];
    for (k, d) in drones.iter().enumerate() {
        for &c in d.region {
            owner[c as usize] = k;
        }
    }
    owner
}

/// The cells: region tint, obstacles dark, outside the area near white.
fn cells(grid: &Grid, at: &Layout, owner: &[usize]) -> Group {
    let s = at.s;
    let mut cells = Group::new().set("shape-rendering", "crispEdges");
    for id in 0..grid.len() as CellId {
        let cell = grid.cell(id);
        let fill = if grid.is_outside(id) {
            "#fafafa"
        } else if !grid.is_free(id) {
            "#4a4a4a"
        } else if owner[id as usize] == usize::MAX {
            "#eeeeee"
        } else {
            colour(owner[id as usize]).1
        };
        cells = cells.add(
            Rectangle::new()
                .set("x", at.left + f64::from(cell.col) * s)
                .set("y", at.top + f64::from(cell.row) * s)
                .set("width", s)
                .set("height", s)
                .set("fill", fill)
                .set("stroke", "white")
                .set("stroke-width", (s / 16.0).min(1.0)),
        );
    }
    cells
}

/// One drone's path, with a direction arrow every few cells.
fn path(grid: &Grid, at: &Layout, cells: &[CellId], dark: &str) -> Group {
    let s = at.s;
    let pts: Vec<String> = cells
        .iter()
        .map(|&c| {
            let (x, y) = at.centre(grid, c);
            format!("{x:.1},{y:.1}")
        })
        .collect();
    let mut g = Group::new();
    g = g.add(
        Polyline::new()
            .set("points", pts.join(" "))
            .set("fill", "none")
            .set("stroke", dark)
            .set("stroke-width", (s / 5.0).max(1.2))
            .set("stroke-linejoin", "round")
            .set("stroke-linecap", "round"),
    );
    let every = (cells.len() / 40).clamp(3, 12);
    for (i, w) in cells.windows(2).enumerate() {
        if i % every == every / 2 {
            g = g.add(arrow(
                at.centre(grid, w[0]),
                at.centre(grid, w[1]),
                (s * 0.42).max(3.0),
                dark,
            ));
        }
    }
    g
}

/// A filled arrow head of size `h` halfway from `a` to `b`, pointing at `b`.
fn arrow(a: (f64, f64), b: (f64, f64), h: f64, dark: &str) -> Polygon {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy).max(1e-9);
    let (ux, uy) = (dx / len, dy / len);
    let (mx, my) = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
    let tip = (mx + ux * h * 0.6, my + uy * h * 0.6);
    let l = (mx - ux * h * 0.4 - uy * h * 0.45, my - uy * h * 0.4 + ux * h * 0.45);
    let r = (mx - ux * h * 0.4 + uy * h * 0.45, my - uy * h * 0.4 - ux * h * 0.45);
    Polygon::new()
        .set(
            "points",
            format!("{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}", tip.0, tip.1, l.0, l.1, r.0, r.1),
        )
        .set("fill", dark)
        .set("stroke", "white")
        .set("stroke-width", 0.5)
}

/// Drone `k`'s launch point: a ringed circle with its number.
fn launch_point((x, y): (f64, f64), s: f64, k: usize) -> Group {
    let r = (s * 0.55).max(5.0);
    Group::new()
        .add(
            Circle::new()
                .set("cx", x)
                .set("cy", y)
                .set("r", r)
                .set("fill", "white")
                .set("stroke", colour(k).0)
                .set("stroke-width", (s / 6.0).max(1.5)),
        )
        .add(
            Text::new(format!("{}", k + 1))
                .set("x", x)
                .set("y", y + r * 0.4)
                .set("font-size", (r * 1.1).max(7.0))
                .set("text-anchor", "middle")
                .set("font-weight", "bold")
                .set("fill", colour(k).0),
        )
}

/// The north arrow in the map's top right corner, pointing to true north
/// on a grid turned `rotation_deg` anticlockwise from east/north.
fn north_arrow(at: &Layout, rotation_deg: f64) -> Group {
    let (nx, ny) = (at.left + at.map_w - 18.0, at.top + 14.0);
    let g = Group::new();
    let g = if rotation_deg == 0.0 {
        g
    } else {
        g.set("transform", format!("rotate({rotation_deg:.2} {nx} {})", ny + 5.0))
    };
    g.add(
        Polygon::new()
            .set(
                "points",
                format!(
                    "{nx},{} {},{} {nx},{} {},{}",
                    ny - 10.0,
                    nx - 7.0,
                    ny + 10.0,
                    ny + 5.0,
                    nx + 7.0,
                    ny + 10.0
                ),
            )
            .set("fill", "#222")
            .set("stroke", "white"),
    )
    .add(
        Text::new("N")
            .set("x", nx)
            .set("y", ny + 24.0)
            .set("font-size", 12)
            .set("text-anchor", "middle")
            .set("font-weight", "bold"),
    )
}

/// A scale bar of a round length near a quarter of the map, and the key.
fn scale_bar(grid: &Grid, at: &Layout) -> Group {
    let map_m = f64::from(grid.cols()) * grid.cell_m();
    let bar_m = [5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0]
        .into_iter()
        .rev()
        .find(|&m| m <= map_m / 4.0)
        .unwrap_or(grid.cell_m());
    let bar_px = bar_m / grid.cell_m() * at.s;
    let by = at.top + at.map_h + 24.0;
    Group::new()
        .add(
            Line::new()
                .set("x1", at.left)
                .set("y1", by)
                .set("x2", at.left + bar_px)
                .set("y2", by)
                .set("stroke", "#222")
                .set("stroke-width", 3),
        )
        .add(
            Text::new(format!("{bar_m} m"))
                .set("x", at.left + bar_px + 8.0)
                .set("y", by + 4.0)
                .set("font-size", 12),
        )
        .add(
            Text::new(format!(
                "cells {} m · obstacles dark grey · outside the area white",
                grid.cell_m()
            ))
            .set("x", at.left + bar_px + 70.0)
            .set("y", by + 4.0)
            .set("font-size", 12)
            .set("fill", "#555"),
        )
}

/// The legend: each drone's swatch and text, then the footer lines.
fn legend(mut doc: Document, at: &Layout, drones: &[DroneLayer], footer: &[String]) -> Document {
    let x = at.legend_x;
    let mut ly = at.top + 8.0;
    doc = doc.add(
        Text::new("Drone energy (λ·distance + γ·turns)")
            .set("x", x)
            .set("y", ly)
            .set("font-size", 13)
            .set("font-weight", "bold"),
    );
    for (k, d) in drones.iter().enumerate() {
        ly += 22.0;
        doc = doc
            .add(
                Rectangle::new()
                    .set("x", x)
                    .set("y", ly - 11.0)
                    .set("width", 14)
                    .set("height", 14)
                    .set("fill", colour(k).1)
                    .set("stroke", colour(k).0)
                    .set("stroke-width", 2),
            )
            .add(
                Text::new(format!("Drone {}  {}", k + 1, d.legend))
                    .set("x", x + 22.0)
                    .set("y", ly + 1.0)
                    .set("font-size", 12),
            );
    }
    ly += 14.0;
    for line in footer {
        ly += 18.0;
        doc = doc.add(
            Text::new(line.as_str())
                .set("x", x)
                .set("y", ly)
                .set("font-size", 12)
                .set("fill", "#333"),
        );
    }
    doc
}
