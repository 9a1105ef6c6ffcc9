//! Briefing pictures: an SVG of the area with obstacles and (geo areas) its
//! outline, each drone's region in its own colour, its path with direction
//! arrows — a line flown more than once drawn as side-by-side passes, each
//! to the right of its direction — its waypoints numbered as the mission
//! numbers them, the launch points, a north arrow, a scale bar and a legend
//! with each drone's figures. Drawn with the `svg` crate.

use crate::area::{CellId, Grid, Outline};
use std::collections::HashMap;
use svg::Document;
use svg::node::element::{Circle, Group, Line, Polygon, Polyline, Rectangle, Text};

/// One drone as drawn.
pub struct DroneLayer<'a> {
    pub region: &'a [CellId],
    pub path: &'a [CellId],
    pub home: CellId,
    /// Legend lines: the first after "Drone k", the others under it.
    pub legend: Vec<String>,
    /// Waypoint cells with their mission sequence numbers.
    pub waypoints: &'a [(CellId, u16)],
}

/// Cell size in pixels from which waypoint numbers are drawn.
pub const MIN_CELL_PX_FOR_NUMBERS: f64 = 10.0;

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
    fn new(grid: &Grid, legend_lines: usize, widest_chars: usize) -> Self {
        let (rows, cols) = (f64::from(grid.rows()), f64::from(grid.cols()));
        let s = (760.0 / cols.max(rows)).clamp(4.0, 32.0);
        let (left, top) = (20.0, 56.0);
        let (map_w, map_h) = (cols * s, rows * s);
        let legend_x = left + map_w + 30.0;
        // DejaVu Sans at 12 px averages under 7 px a character.
        let width = legend_x + (widest_chars as f64 * 6.3 + 30.0).max(430.0);
        let height = (top + map_h + 72.0).max(top + 30.0 + 22.0 * (legend_lines as f64 + 2.0));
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

/// Whether a plan of `grid` is drawn with waypoint numbers.
pub fn numbers_drawn(grid: &Grid) -> bool {
    Layout::new(grid, 0, 0).s >= MIN_CELL_PX_FOR_NUMBERS
}

/// Draws a plan. `title` heads the picture, `footer` sits under the legend.
pub fn plan_svg(
    grid: &Grid,
    outline: &Outline,
    title: &str,
    drones: &[DroneLayer],
    footer: &[String],
) -> Document {
    let lines = drones.iter().map(|d| d.legend.len().max(1)).sum::<usize>() + footer.len();
    let widest = drones
        .iter()
        .flat_map(|d| d.legend.iter())
        .chain(footer)
        .map(|l| l.chars().count() + 10)
        .max()
        .unwrap_or(0);
    let mut footer = footer.to_vec();
    footer
        .push(format!("cells {} m · obstacles dark grey · outside the area white", grid.cell_m()));
    let footer = footer.as_slice();
    let at = Layout::new(grid, lines + 1, widest);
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
    doc = doc.add(outline_layer(grid, &at, outline));
    for (k, d) in drones.iter().enumerate() {
        doc = doc.add(path(grid, &at, d.path, colour(k).0));
    }
    if at.s >= MIN_CELL_PX_FOR_NUMBERS {
        for (k, d) in drones.iter().enumerate() {
            doc = doc.add(waypoint_numbers(grid, &at, d, colour(k).0));
        }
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

/// One drone's path, with a direction arrow every few cells. A line
/// between two cells flown more than once is drawn as passes side by side,
/// each moved to the right of its own direction, so that out and back
/// can be told apart and every arrow can be followed.
fn path(grid: &Grid, at: &Layout, cells: &[CellId], dark: &str) -> Group {
    let s = at.s;
    let mut flown: HashMap<(CellId, CellId), u32> = HashMap::new();
    for w in cells.windows(2) {
        *flown.entry((w[0].min(w[1]), w[0].max(w[1]))).or_default() += 1;
    }
    let off = s * 0.2;
    let segments: Vec<((f64, f64), (f64, f64))> = cells
        .windows(2)
        .map(|w| {
            let (a, b) = (at.centre(grid, w[0]), at.centre(grid, w[1]));
            if flown[&(w[0].min(w[1]), w[0].max(w[1]))] < 2 {
                return (a, b);
            }
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = dx.hypot(dy).max(1e-9);
            // Right of the direction of flight on a page whose y grows down.
            let (nx, ny) = (-dy / len * off, dx / len * off);
            ((a.0 + nx, a.1 + ny), (b.0 + nx, b.1 + ny))
        })
        .collect();
    let pts: Vec<String> = segments
        .iter()
        .flat_map(|(a, b)| [a, b])
        .map(|p| format!("{:.1},{:.1}", p.0, p.1))
        .collect();
    let mut g = Group::new();
    g = g.add(
        Polyline::new()
            .set("points", pts.join(" "))
            .set("fill", "none")
            .set("stroke", dark)
            .set("stroke-width", (s / 7.0).max(1.0))
            .set("stroke-linejoin", "round")
            .set("stroke-linecap", "round"),
    );
    let every = (cells.len() / 40).clamp(3, 12);
    for (i, &(a, b)) in segments.iter().enumerate() {
        if i % every == every / 2 {
            g = g.add(arrow(a, b, (s * 0.42).max(3.0), dark));
        }
    }
    g
}

/// The area's outline (dark) and the obstacles' (red), dashed, over the cells.
fn outline_layer(grid: &Grid, at: &Layout, outline: &Outline) -> Group {
    let (west, north) = grid.corner_m();
    let page = |&(e, n): &(f64, f64)| {
        let x = at.left + (e - west) / grid.cell_m() * at.s;
        let y = at.top + (north - n) / grid.cell_m() * at.s;
        format!("{x:.1},{y:.1}")
    };
    let mut g = Group::new().set("fill", "none").set("stroke-width", 1.6);
    for (rings, stroke) in [(&outline.area, "#222"), (&outline.obstacles, "#b00020")] {
        for ring in rings {
            let pts: Vec<String> = ring.iter().map(page).collect();
            g = g.add(
                Polygon::new()
                    .set("points", pts.join(" "))
                    .set("stroke", stroke)
                    .set("stroke-dasharray", "6 3"),
            );
        }
    }
    g
}

/// Each waypoint's mission sequence number in a small tag beside it (the
/// numbers of a cell passed more than once in one tag: "3,57").
/// A launch cell's tag goes beyond its circle.
fn waypoint_numbers(grid: &Grid, at: &Layout, d: &DroneLayer, dark: &str) -> Group {
    let waypoints = d.waypoints;
    let size = (at.s * 0.42).clamp(6.0, 11.0);
    let mut g = Group::new().set("font-size", size).set("text-anchor", "middle");
    let mut tags: Vec<(CellId, String)> = Vec::new();
    for &(c, seq) in waypoints {
        match tags.iter_mut().find(|t| t.0 == c) {
            Some(t) => t.1 = format!("{},{seq}", t.1),
            None => tags.push((c, seq.to_string())),
        }
    }
    for (c, text) in tags {
        let (x, y) = at.centre(grid, c);
        let reach = if c == d.home { at.s * 0.55 + 4.0 } else { at.s * 0.22 };
        let (tx, ty) = (x + at.s * 0.06 + reach, y - reach);
        let w = size * 0.62 * text.len() as f64 + 3.0;
        g = g
            .add(
                Rectangle::new()
                    .set("x", tx - w / 2.0)
                    .set("y", ty - size * 0.85)
                    .set("width", w)
                    .set("height", size * 1.1)
                    .set("rx", 2)
                    .set("fill", "white")
                    .set("fill-opacity", 0.85)
                    .set("stroke", dark)
                    .set("stroke-width", 0.6),
            )
            .add(Text::new(text).set("x", tx).set("y", ty).set("fill", dark));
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

/// The north arrow under the map's right corner, pointing to true north
/// on a grid turned `rotation_deg` anticlockwise from east/north.
fn north_arrow(at: &Layout, rotation_deg: f64) -> Group {
    // Below the map's right corner, clear of any launch point.
    let (nx, ny) = (at.left + at.map_w - 18.0, at.top + at.map_h + 22.0);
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
}

/// The legend: each drone's swatch and text, then the footer lines.
fn legend(mut doc: Document, at: &Layout, drones: &[DroneLayer], footer: &[String]) -> Document {
    let x = at.legend_x;
    let mut ly = at.top + 8.0;
    doc = doc.add(
        Text::new("Drones: energy (λ·distance + γ·turns), flight time, cells, distance")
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
                Text::new(format!(
                    "Drone {}  {}",
                    k + 1,
                    d.legend.first().map_or("", String::as_str)
                ))
                .set("x", x + 22.0)
                .set("y", ly + 1.0)
                .set("font-size", 12),
            );
        for line in d.legend.iter().skip(1) {
            ly += 17.0;
            doc = doc.add(
                Text::new(line.as_str())
                    .set("x", x + 22.0)
                    .set("y", ly + 1.0)
                    .set("font-size", 12)
                    .set("fill", "#333"),
            );
        }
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
