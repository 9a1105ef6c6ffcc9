//! The local plane a geo-referenced area is planned on: an azimuthal
//! equidistant projection about an origin on the WGS84 ellipsoid, computed
//! with `geo`'s geodesic (Karney) bearing/distance/destination. Over a survey
//! area of a few kilometres this is a tangent plane to well under a
//! centimetre per hundred metres, and it inverts exactly.

use geo::{Bearing, Destination, Distance, Geodesic, Point};
use serde::{Deserialize, Serialize};

/// Latitude/longitude in degrees (WGS84).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatLon {
    pub lat: f64,
    pub lon: f64,
}

impl LatLon {
    /// Checks the ranges a real position has.
    pub fn new(lat: f64, lon: f64) -> Result<Self, String> {
        if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
            return Err(format!("latitude {lat} is outside -90..=90"));
        }
        if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
            return Err(format!("longitude {lon} is outside -180..=180"));
        }
        Ok(LatLon { lat, lon })
    }

    /// Parses `LAT,LON`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once(',')
            .ok_or_else(|| format!("'{s}' is not LAT,LON (e.g. 43.0008,-78.7890)"))?;
        let lat: f64 =
            a.trim().parse().map_err(|_| format!("latitude '{a}' in '{s}' is not a number"))?;
        let lon: f64 =
            b.trim().parse().map_err(|_| format!("longitude '{b}' in '{s}' is not a number"))?;
        LatLon::new(lat, lon)
    }

    fn point(self) -> Point<f64> {
        Point::new(self.lon, self.lat)
    }
}

/// A local frame in metres about `origin`: x east and y north, or with a
/// `rotation_deg` the grid's axes turned that many degrees anticlockwise
/// from east/north (the cell grid laid along the area's long edge).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalFrame {
    pub origin: LatLon,
    #[serde(default)]
    pub rotation_deg: f64,
}

impl LocalFrame {
    pub fn new(origin: LatLon) -> Self {
        LocalFrame { origin, rotation_deg: 0.0 }
    }

    /// A frame whose x axis points `rotation_deg` anticlockwise from east.
    pub fn rotated(origin: LatLon, rotation_deg: f64) -> Self {
        LocalFrame { origin, rotation_deg }
    }

    /// (east, north) metres of a frame position (x, y).
    pub fn east_north(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (x * c - y * s, x * s + y * c)
    }

    /// The frame position (x, y) of (east, north) metres.
    pub fn from_east_north(&self, east: f64, north: f64) -> (f64, f64) {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (east * c + north * s, -east * s + north * c)
    }

    /// Frame metres (x, y) of a position (east, north without a rotation).
    pub fn to_local(&self, p: LatLon) -> (f64, f64) {
        let o = self.origin.point();
        let q = p.point();
        let d = Geodesic.distance(o, q);
        if d < 1e-9 {
            return (0.0, 0.0);
        }
        let b = Geodesic.bearing(o, q).to_radians();
        self.from_east_north(d * b.sin(), d * b.cos())
    }

    /// The position at frame metres (x, y).
    pub fn to_geo(&self, x: f64, y: f64) -> LatLon {
        let (east, north) = self.east_north(x, y);
        let d = east.hypot(north);
        if d < 1e-9 {
            return self.origin;
        }
        let bearing = east.atan2(north).to_degrees();
        let p = Geodesic.destination(self.origin.point(), bearing, d);
        LatLon { lat: p.y(), lon: p.x() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_within_a_millimetre() {
        let f = LocalFrame::new(LatLon::new(43.0008, -78.789).unwrap());
        for &(e, n) in &[(0.0, 0.0), (1500.0, -800.0), (-2500.0, 2500.0), (10.0, 0.0)] {
            let g = f.to_geo(e, n);
            let (e2, n2) = f.to_local(g);
            assert!((e - e2).abs() < 1e-3 && (n - n2).abs() < 1e-3, "{e},{n} -> {e2},{n2}");
        }
    }

    #[test]
    fn a_degree_of_latitude_is_about_111_km() {
        let f = LocalFrame::new(LatLon::new(45.0, 7.0).unwrap());
        let (e, n) = f.to_local(LatLon::new(46.0, 7.0).unwrap());
        assert!(e.abs() < 1e-6);
        assert!((n - 111_141.0).abs() < 50.0, "{n}");
    }

    #[test]
    fn a_rotated_frame_turns_its_axes_anticlockwise() {
        let o = LatLon::new(43.0008, -78.789).unwrap();
        let f = LocalFrame::rotated(o, 30.0);
        // 100 m along the frame's x axis is 100 m at 30° north of east.
        let (e, n) = LocalFrame::new(o).to_local(f.to_geo(100.0, 0.0));
        assert!((e - 86.6025).abs() < 1e-3 && (n - 50.0).abs() < 1e-3, "{e},{n}");
        for &(x, y) in &[(0.0, 0.0), (1500.0, -800.0), (-250.0, 40.0)] {
            let (x2, y2) = f.to_local(f.to_geo(x, y));
            assert!((x - x2).abs() < 1e-3 && (y - y2).abs() < 1e-3, "{x},{y} -> {x2},{y2}");
        }
    }

    #[test]
    fn parse_rejects_garbage() {
        assert!(LatLon::parse("43.1").is_err());
        assert!(LatLon::parse("a,b").is_err());
        assert!(LatLon::parse("91,0").is_err());
        assert_eq!(LatLon::parse(" 43.5 , -78.25").unwrap().lon, -78.25);
    }
}
