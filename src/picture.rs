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

/// Draws a plan. `title` heads the picture, `footer` sits under the legend.
pub fn plan_svg(grid: &Grid, title: &str, drones: &[DroneLayer], footer: &[String]) -> Document {
    let (rows, cols) = (f64::from(grid.rows()), f64::from(grid.cols()));
    let s = (760.0 / cols.max(rows)).clamp(4.0, 32.0);
    let (left, top) = (20.0, 56.0);
    let (map_w, map_h) = (cols * s, rows * s);
    let legend_x = left + map_w + 30.0;
    let width = legend_x + 430.0;
    let height = (top + map_h + 60.0)
        .max(top + 30.0 + 22.0 * (drones.len() as f64 + footer.len() as f64 + 2.0));
    let centre = |c: CellId| {
        let cell = grid.cell(c);
        (left + (f64::from(cell.col) + 0.5) * s, top + (f64::from(cell.row) + 0.5) * s)
    };
    let mut owner = vec![usize::MAX; grid.len()];
    for (k, d) in drones.iter().enumerate() {
        for &c in d.region {
            owner[c as usize] = k;
        }
    }
    let mut doc = Document::new()
        .set("viewBox", (0, 0, width.ceil(), height.ceil()))
        .set("width", width.ceil())
        .set("height", height.ceil())
        .set("font-family", "DejaVu Sans, Helvetica, Arial, sans-serif");
    doc = doc.add(Rectangle::new().set("width", "100%").set("height", "100%").set("fill", "white"));
    doc = doc.add(
        Text::new(title)
            .set("x", left)
            .set("y", 30)
            .set("font-size", 18)
            .set("font-weight", "bold"),
    );

    // Cells: region tint, obstacles dark.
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
                .set("x", left + f64::from(cell.col) * s)
                .set("y", top + f64::from(cell.row) * s)
                .set("width", s)
                .set("height", s)
                .set("fill", fill)
                .set("stroke", "white")
                .set("stroke-width", (s / 16.0).min(1.0)),
        );
    }
    doc = doc.add(cells);

    // Paths with arrows every few cells.
    for (k, d) in drones.iter().enumerate() {
        let dark = colour(k).0;
        let pts: Vec<String> = d
            .path
            .iter()
            .map(|&c| {
                let (x, y) = centre(c);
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
        let every = (d.path.len() / 40).clamp(3, 12);
        for (i, w) in d.path.windows(2).enumerate() {
            if i % every != every / 2 {
                continue;
            }
            let (a, b) = (centre(w[0]), centre(w[1]));
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = dx.hypot(dy).max(1e-9);
            let (ux, uy) = (dx / len, dy / len);
            let (mx, my) = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
            let h = (s * 0.42).max(3.0);
            let tip = (mx + ux * h * 0.6, my + uy * h * 0.6);
            let l = (mx - ux * h * 0.4 - uy * h * 0.45, my - uy * h * 0.4 + ux * h * 0.45);
            let r = (mx - ux * h * 0.4 + uy * h * 0.45, my - uy * h * 0.4 - ux * h * 0.45);
            g = g.add(
                Polygon::new()
                    .set(
                        "points",
                        format!(
                            "{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}",
                            tip.0, tip.1, l.0, l.1, r.0, r.1
                        ),
                    )
                    .set("fill", dark)
                    .set("stroke", "white")
                    .set("stroke-width", 0.5),
            );
        }
        doc = doc.add(g);
    }

    // Launch points on top.
    for (k, d) in drones.iter().enumerate() {
        let (x, y) = centre(d.home);
        let r = (s * 0.55).max(5.0);
        doc = doc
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
            );
    }

    // North arrow and scale bar.
    let (nx, ny) = (left + map_w - 18.0, top + 14.0);
    doc = doc
        .add(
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
        );
    let map_m = cols * grid.cell_m();
    let bar_m = [5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0]
        .into_iter()
        .rev()
        .find(|&m| m <= map_m / 4.0)
        .unwrap_or(grid.cell_m());
    let bar_px = bar_m / grid.cell_m() * s;
    let by = top + map_h + 24.0;
    doc = doc
        .add(
            Line::new()
                .set("x1", left)
                .set("y1", by)
                .set("x2", left + bar_px)
                .set("y2", by)
                .set("stroke", "#222")
                .set("stroke-width", 3),
        )
        .add(
            Text::new(format!("{bar_m} m"))
                .set("x", left + bar_px + 8.0)
                .set("y", by + 4.0)
                .set("font-size", 12),
        )
        .add(
            Text::new(format!(
                "cells {} m · obstacles dark grey · outside the area white",
                grid.cell_m()
            ))
            .set("x", left + bar_px + 70.0)
            .set("y", by + 4.0)
            .set("font-size", 12)
            .set("fill", "#555"),
        );

    // Legend.
    let mut ly = top + 8.0;
    doc = doc.add(
        Text::new("Drone energy (λ·distance + γ·turns)")
            .set("x", legend_x)
            .set("y", ly)
            .set("font-size", 13)
            .set("font-weight", "bold"),
    );
    for (k, d) in drones.iter().enumerate() {
        ly += 22.0;
        doc = doc
            .add(
                Rectangle::new()
                    .set("x", legend_x)
                    .set("y", ly - 11.0)
                    .set("width", 14)
                    .set("height", 14)
                    .set("fill", colour(k).1)
                    .set("stroke", colour(k).0)
                    .set("stroke-width", 2),
            )
            .add(
                Text::new(format!("Drone {}  {}", k + 1, d.legend))
                    .set("x", legend_x + 22.0)
                    .set("y", ly + 1.0)
                    .set("font-size", 12),
            );
    }
    ly += 14.0;
    for line in footer {
        ly += 18.0;
        doc = doc.add(
            Text::new(line.as_str())
                .set("x", legend_x)
                .set("y", ly)
                .set("font-size", 12)
                .set("fill", "#333"),
        );
    }
    doc
}
