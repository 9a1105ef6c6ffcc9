//! Geo-referenced areas: a GeoJSON Polygon/MultiPolygon (holes and features
//! with `"role": "obstacle"` are obstacles, Points are launch points) or the
//! geofence of a QGroundControl `.plan` (inclusion polygons/circles are the
//! area, exclusion ones obstacles, `plannedHomePosition` the launch point).
//! Coordinates are projected to a local metric frame about the area's centre.

use super::{Area, AreaError, LatLon, LoadOptions, LocalFrame, rasterise};
use geo::{Coord, LineString, MapCoords, Polygon};
use geojson::{GeoJson, GeometryValue};
use serde_json::Value;

/// Polygons of an area in lat/lon before projection.
#[derive(Clone, Debug, Default)]
pub(super) struct RawArea {
    pub(super) include: Vec<Vec<LatLon>>,
    pub(super) exclude: Vec<Vec<LatLon>>,
    pub(super) homes: Vec<LatLon>,
}

/// An area as polygons in a local metric frame, before it is cut into cells.
#[derive(Clone, Debug)]
pub struct GeoArea {
    pub frame: LocalFrame,
    /// Polygons whose union is the area to survey (local metres).
    pub include: Vec<Polygon<f64>>,
    /// Obstacles / no-fly polygons (local metres).
    pub exclude: Vec<Polygon<f64>>,
    /// Launch points found in the file.
    pub homes: Vec<LatLon>,
}

impl GeoArea {
    /// The same area in a frame whose axes are turned `deg` anticlockwise
    /// from east/north: cut into cells, its grid then runs along that angle.
    pub fn rotated(mut self, deg: f64) -> GeoArea {
        let from = self.frame;
        let to = LocalFrame::rotated(from.origin, from.rotation_deg + deg);
        let turn = |p: &Polygon<f64>| {
            p.map_coords(|c| {
                let (e, n) = from.east_north(c.x, c.y);
                let (x, y) = to.from_east_north(e, n);
                Coord { x, y }
            })
        };
        self.include = self.include.iter().map(turn).collect();
        self.exclude = self.exclude.iter().map(turn).collect();
        self.frame = to;
        self
    }

    /// The directions of the area's outer edges, degrees in [0, 90) (a grid
    /// at any of them runs along that edge), longest edges first.
    pub fn edge_directions(&self) -> Vec<f64> {
        let mut edges: Vec<(f64, f64)> = Vec::new();
        for p in &self.include {
            for l in p.exterior().lines() {
                let (dx, dy) = (l.end.x - l.start.x, l.end.y - l.start.y);
                let len = dx.hypot(dy);
                if len > 1e-6 {
                    let (e, n) = self.frame.east_north(dx, dy);
                    edges.push((len, n.atan2(e).to_degrees().rem_euclid(90.0)));
                }
            }
        }
        edges.sort_by(|a, b| b.0.total_cmp(&a.0));
        edges.into_iter().map(|(_, a)| a).collect()
    }

    /// Cuts the area into cells and snaps the launch points to them.
    pub fn into_area(self, name: &str, opts: &LoadOptions) -> Result<Area, AreaError> {
        let grid = rasterise(name, &self, opts)?;
        let ring = |p: &Polygon<f64>| p.exterior().coords().map(|c| (c.x, c.y)).collect();
        let outline = super::Outline {
            area: self.include.iter().map(ring).collect(),
            obstacles: self.exclude.iter().map(ring).collect(),
        };
        let mut area = Area { grid, starts: Vec::new(), source: name.to_string(), outline };
        if area.grid.free_count() == 0 {
            return Err(AreaError::new(
                name,
                None,
                format!(
                    "no {} m cell fits inside the area clear of the obstacles; use a smaller --cell-m",
                    opts.cell_m
                ),
            ));
        }
        for (i, h) in self.homes.iter().enumerate() {
            let id = area.start_from_latlon(*h, &format!("{name}: launch point {}", i + 1))?;
            area.starts.push(id);
        }
        Ok(area)
    }
}

pub(super) fn latlon(name: &str, loc: &str, lat: f64, lon: f64) -> Result<LatLon, AreaError> {
    LatLon::new(lat, lon).map_err(|m| AreaError::new(name, Some(loc.to_string()), m))
}

fn ring_from_positions(
    name: &str,
    loc: &str,
    ring: &[geojson::Position],
) -> Result<Vec<LatLon>, AreaError> {
    let mut out = Vec::with_capacity(ring.len());
    for (k, p) in ring.iter().enumerate() {
        let s = p.as_slice();
        if s.len() < 2 {
            return Err(AreaError::new(
                name,
                Some(loc.to_string()),
                format!(
                    "position {k} has {} numbers; a position is [longitude, latitude]",
                    s.len()
                ),
            ));
        }
        out.push(latlon(name, loc, s[1], s[0])?);
    }
    check_ring(name, loc, out)
}

pub(super) fn check_ring(
    name: &str,
    loc: &str,
    mut ring: Vec<LatLon>,
) -> Result<Vec<LatLon>, AreaError> {
    if ring.first() == ring.last() && ring.len() > 1 {
        ring.pop();
    }
    if ring.len() < 3 {
        return Err(AreaError::new(
            name,
            Some(loc.to_string()),
            format!(
                "a polygon ring needs at least 3 distinct corners, this one has {}",
                ring.len()
            ),
        ));
    }
    Ok(ring)
}

#[derive(Clone, Copy, PartialEq)]
enum Role {
    Area,
    Obstacle,
    Home,
}

fn feature_role(
    name: &str,
    loc: &str,
    props: Option<&serde_json::Map<String, Value>>,
) -> Result<Option<Role>, AreaError> {
    let Some(props) = props else { return Ok(None) };
    if props.get("obstacle").and_then(Value::as_bool) == Some(true) {
        return Ok(Some(Role::Obstacle));
    }
    match props.get("role").map(|v| v.as_str()) {
        None => Ok(None),
        Some(Some("area")) => Ok(Some(Role::Area)),
        Some(Some("obstacle")) => Ok(Some(Role::Obstacle)),
        Some(Some("home" | "start" | "launch")) => Ok(Some(Role::Home)),
        Some(other) => Err(AreaError::new(
            name,
            Some(loc.to_string()),
            format!("property \"role\" is {other:?}; use \"area\", \"obstacle\" or \"home\""),
        )),
    }
}

fn add_geometry(
    name: &str,
    loc: &str,
    value: &GeometryValue,
    role: Option<Role>,
    raw: &mut RawArea,
) -> Result<(), AreaError> {
    let add_polygon =
        |rings: &Vec<Vec<geojson::Position>>, raw: &mut RawArea| -> Result<(), AreaError> {
            let Some(outer) = rings.first() else {
                return Err(AreaError::new(name, Some(loc.to_string()), "a polygon with no rings"));
            };
            let outer = ring_from_positions(name, loc, outer)?;
            if role == Some(Role::Obstacle) {
                raw.exclude.push(outer);
            } else {
                raw.include.push(outer);
            }
            for hole in &rings[1..] {
                raw.exclude.push(ring_from_positions(name, &format!("{loc} (hole)"), hole)?);
            }
            Ok(())
        };
    match value {
        GeometryValue::Polygon { coordinates } => add_polygon(coordinates, raw),
        GeometryValue::MultiPolygon { coordinates } => {
            for poly in coordinates {
                add_polygon(poly, raw)?;
            }
            Ok(())
        }
        GeometryValue::Point { coordinates } => {
            let s = coordinates.as_slice();
            if s.len() < 2 || role == Some(Role::Obstacle) || role == Some(Role::Area) {
                return Err(AreaError::new(
                    name,
                    Some(loc.to_string()),
                    "a Point can only be a launch point ([longitude, latitude])",
                ));
            }
            raw.homes.push(latlon(name, loc, s[1], s[0])?);
            Ok(())
        }
        GeometryValue::GeometryCollection { geometries } => {
            for g in geometries {
                add_geometry(name, loc, &g.value, role, raw)?;
            }
            Ok(())
        }
        other => Err(AreaError::new(
            name,
            Some(loc.to_string()),
            format!(
                "{} geometries are not supported; use Polygon or MultiPolygon for the area and obstacles, Point for launch points",
                other.type_name()
            ),
        )),
    }
}

/// Parses a GeoJSON area (a Geometry, a Feature or a FeatureCollection).
pub fn parse_geojson(name: &str, text: &str) -> Result<GeoArea, AreaError> {
    let gj: GeoJson =
        text.parse().map_err(|e| AreaError::new(name, None, format!("not valid GeoJSON: {e}")))?;
    let mut raw = RawArea::default();
    match &gj {
        GeoJson::Geometry(g) => add_geometry(name, "geometry", &g.value, None, &mut raw)?,
        GeoJson::Feature(f) => add_feature(name, "feature 1", f, &mut raw)?,
        GeoJson::FeatureCollection(fc) => {
            for (i, f) in fc.features.iter().enumerate() {
                let loc = match &f.id {
                    Some(id) => format!("feature {} (id {:?})", i + 1, id),
                    None => format!("feature {}", i + 1),
                };
                add_feature(name, &loc, f, &mut raw)?;
            }
        }
    }
    project(
        name,
        raw,
        "no Polygon or MultiPolygon area found (obstacles alone do not make an area)",
    )
}

fn add_feature(
    name: &str,
    loc: &str,
    f: &geojson::Feature,
    raw: &mut RawArea,
) -> Result<(), AreaError> {
    let role = feature_role(name, loc, f.properties.as_ref())?;
    match &f.geometry {
        Some(g) => add_geometry(name, loc, &g.value, role, raw),
        None => Ok(()),
    }
}

fn json_f64(v: &Value, name: &str, loc: &str, what: &str) -> Result<f64, AreaError> {
    v.as_f64().ok_or_else(|| {
        AreaError::new(name, Some(loc.to_string()), format!("{what} must be a number, found {v}"))
    })
}

fn json_latlon(v: &Value, name: &str, loc: &str) -> Result<LatLon, AreaError> {
    let arr = v.as_array().filter(|a| a.len() >= 2).ok_or_else(|| {
        AreaError::new(
            name,
            Some(loc.to_string()),
            format!("expected [latitude, longitude], found {v}"),
        )
    })?;
    let lat = json_f64(&arr[0], name, loc, "latitude")?;
    let lon = json_f64(&arr[1], name, loc, "longitude")?;
    latlon(name, loc, lat, lon)
}

/// Parses the geofence of a QGroundControl `.plan` file.
pub fn parse_qgc_plan(name: &str, text: &str) -> Result<GeoArea, AreaError> {
    let root: Value = serde_json::from_str(text)
        .map_err(|e| AreaError::new(name, None, format!("not valid JSON: {e}")))?;
    if root.get("fileType").and_then(Value::as_str) != Some("Plan") {
        return Err(AreaError::new(
            name,
            Some("fileType".into()),
            "not a QGroundControl plan (fileType must be \"Plan\")",
        ));
    }
    let mut raw = RawArea::default();
    let fence = root.get("geoFence");
    let polygons = fence.and_then(|f| f.get("polygons")).and_then(Value::as_array);
    for (i, p) in polygons.into_iter().flatten().enumerate() {
        let loc = format!("geoFence.polygons[{i}]");
        let inclusion = p.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let pts = p.get("polygon").and_then(Value::as_array).ok_or_else(|| {
            AreaError::new(
                name,
                Some(loc.clone()),
                "missing \"polygon\": an array of [latitude, longitude]",
            )
        })?;
        let ring = pts.iter().map(|v| json_latlon(v, name, &loc)).collect::<Result<Vec<_>, _>>()?;
        let ring = check_ring(name, &loc, ring)?;
        if inclusion {
            raw.include.push(ring);
        } else {
            raw.exclude.push(ring);
        }
    }
    let circles = fence.and_then(|f| f.get("circles")).and_then(Value::as_array);
    for (i, c) in circles.into_iter().flatten().enumerate() {
        let loc = format!("geoFence.circles[{i}]");
        let inclusion = c.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let circle = c
            .get("circle")
            .ok_or_else(|| AreaError::new(name, Some(loc.clone()), "missing \"circle\""))?;
        let centre = json_latlon(circle.get("center").unwrap_or(&Value::Null), name, &loc)?;
        let radius = json_f64(circle.get("radius").unwrap_or(&Value::Null), name, &loc, "radius")?;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(AreaError::new(name, Some(loc), format!("radius {radius} m must be > 0")));
        }
        // Inclusion circles become an inscribed polygon (inside the circle),
        // exclusion circles a circumscribed one (covering it): both err on the safe side.
        let ring = circle_ring(centre, radius, !inclusion);
        if inclusion {
            raw.include.push(ring);
        } else {
            raw.exclude.push(ring);
        }
    }
    if let Some(home) = root.get("mission").and_then(|m| m.get("plannedHomePosition"))
        && !home.is_null()
    {
        raw.homes.push(json_latlon(home, name, "mission.plannedHomePosition")?);
    }
    project(
        name,
        raw,
        "the plan has no inclusion geofence (polygon or circle) to survey; draw the area in QGroundControl's GeoFence tab",
    )
}

fn circle_ring(centre: LatLon, radius: f64, circumscribe: bool) -> Vec<LatLon> {
    const SIDES: usize = 64;
    let frame = LocalFrame::new(centre);
    let r =
        if circumscribe { radius / (std::f64::consts::PI / SIDES as f64).cos() } else { radius };
    (0..SIDES)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / SIDES as f64;
            frame.to_geo(r * a.cos(), r * a.sin())
        })
        .collect()
}

pub(super) fn project(name: &str, raw: RawArea, none_msg: &str) -> Result<GeoArea, AreaError> {
    if raw.include.is_empty() {
        return Err(AreaError::new(name, None, none_msg));
    }
    let (mut lat0, mut lat1, mut lon0, mut lon1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in raw.include.iter().flatten() {
        lat0 = lat0.min(p.lat);
        lat1 = lat1.max(p.lat);
        lon0 = lon0.min(p.lon);
        lon1 = lon1.max(p.lon);
    }
    let frame = LocalFrame::new(LatLon { lat: (lat0 + lat1) / 2.0, lon: (lon0 + lon1) / 2.0 });
    let to_poly = |ring: &Vec<LatLon>| {
        let coords: Vec<Coord<f64>> = ring
            .iter()
            .map(|p| {
                let (x, y) = frame.to_local(*p);
                Coord { x, y }
            })
            .collect();
        Polygon::new(LineString::from(coords), vec![])
    };
    Ok(GeoArea {
        frame,
        include: raw.include.iter().map(to_poly).collect(),
        exclude: raw.exclude.iter().map(to_poly).collect(),
        homes: raw.homes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geojson_polygon_with_hole_and_home() {
        let text = r#"{"type":"FeatureCollection","features":[
          {"type":"Feature","properties":{},"geometry":{"type":"Polygon","coordinates":[
            [[-78.79,43.00],[-78.788,43.00],[-78.788,43.001],[-78.79,43.001],[-78.79,43.00]],
            [[-78.7893,43.0004],[-78.7890,43.0004],[-78.7890,43.0006],[-78.7893,43.0006],[-78.7893,43.0004]]]}},
          {"type":"Feature","properties":{"role":"home"},"geometry":{"type":"Point","coordinates":[-78.7895,43.0001]}}]}"#;
        let g = parse_geojson("a.geojson", text).unwrap();
        assert_eq!(g.include.len(), 1);
        assert_eq!(g.exclude.len(), 1);
        assert_eq!(g.homes.len(), 1);
    }

    #[test]
    fn geojson_errors_name_the_feature() {
        let text = r#"{"type":"FeatureCollection","features":[
          {"type":"Feature","properties":{},"geometry":{"type":"LineString","coordinates":[[0,0],[1,1]]}}]}"#;
        let e = parse_geojson("a.geojson", text).unwrap_err();
        assert_eq!(e.location.as_deref(), Some("feature 1"));
        assert!(e.message.contains("LineString"), "{e}");
        let bad_lat = r#"{"type":"Polygon","coordinates":[[[0,95],[1,0],[1,1],[0,95]]]}"#;
        assert!(parse_geojson("b.geojson", bad_lat).unwrap_err().message.contains("latitude"));
        assert!(parse_geojson("c.geojson", "{").unwrap_err().message.contains("GeoJSON"));
    }

    #[test]
    fn qgc_plan_fence() {
        let text = r#"{"fileType":"Plan","version":1,"groundStation":"QGroundControl",
          "geoFence":{"version":2,"polygons":[
             {"inclusion":true,"version":1,"polygon":[[43.0,-78.79],[43.0,-78.788],[43.001,-78.788],[43.001,-78.79]]},
             {"inclusion":false,"version":1,"polygon":[[43.0004,-78.7893],[43.0004,-78.789],[43.0006,-78.789]]}],
           "circles":[{"inclusion":false,"version":1,"circle":{"center":[43.0002,-78.7885],"radius":15}}]},
          "mission":{"plannedHomePosition":[43.0001,-78.7895,180],"items":[],"version":2}}"#;
        let g = parse_qgc_plan("p.plan", text).unwrap();
        assert_eq!(g.include.len(), 1);
        assert_eq!(g.exclude.len(), 2);
        assert_eq!(g.homes.len(), 1);
        let none = r#"{"fileType":"Plan","geoFence":{"polygons":[]}}"#;
        assert!(parse_qgc_plan("p.plan", none).unwrap_err().message.contains("inclusion"));
        let wrong = r#"{"fileType":"Mission"}"#;
        assert!(parse_qgc_plan("p.plan", wrong).unwrap_err().message.contains("fileType"));
    }
}
