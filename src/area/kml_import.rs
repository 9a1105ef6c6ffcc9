//! KML areas (Google Earth, QGroundControl and Mission Planner exports),
//! read with the `kml` crate: every Polygon is area to survey and its
//! `innerBoundaryIs` rings are obstacles; a Placemark is an obstacle as a
//! whole when its ExtendedData says `role` = `obstacle` (as GeoJSON's
//! property does) or its name begins with "obstacle" or "no-fly"; Points
//! are launch points (in file order). Coordinates are `lon,lat[,alt]`;
//! altitudes are ignored.

use super::geo_import::{GeoArea, RawArea, check_ring, latlon, project};
use super::{AreaError, LatLon};
use kml::Kml;
use kml::types::{Element, Geometry, LinearRing, Placemark};

/// Parses a KML document into an area.
pub fn parse_kml(name: &str, text: &str) -> Result<GeoArea, AreaError> {
    let doc: Kml =
        text.parse().map_err(|e| AreaError::new(name, None, format!("not valid KML: {e}")))?;
    let mut raw = RawArea::default();
    let mut count = 0;
    walk(name, &doc, &mut raw, &mut count)?;
    project(
        name,
        raw,
        "no Polygon found: the area to survey is a Placemark with a Polygon (obstacles alone do not make an area)",
    )
}

fn walk(name: &str, k: &Kml, raw: &mut RawArea, count: &mut usize) -> Result<(), AreaError> {
    match k {
        Kml::KmlDocument(d) => d.elements.iter().try_for_each(|e| walk(name, e, raw, count)),
        Kml::Document { elements, .. } => {
            elements.iter().try_for_each(|e| walk(name, e, raw, count))
        }
        Kml::Folder(f) => f.elements.iter().try_for_each(|e| walk(name, e, raw, count)),
        Kml::Placemark(p) => {
            *count += 1;
            let loc = match &p.name {
                Some(n) => format!("Placemark {} ({n:?})", *count),
                None => format!("Placemark {}", *count),
            };
            match &p.geometry {
                Some(g) => geometry(name, &loc, g, is_obstacle(p), raw),
                None => Ok(()),
            }
        }
        Kml::Polygon(_) | Kml::Point(_) | Kml::MultiGeometry(_) => {
            let g = match k {
                Kml::Polygon(p) => Geometry::Polygon(p.clone()),
                Kml::Point(p) => Geometry::Point(p.clone()),
                Kml::MultiGeometry(m) => Geometry::MultiGeometry(m.clone()),
                _ => return Ok(()),
            };
            geometry(name, "geometry", &g, false, raw)
        }
        _ => Ok(()),
    }
}

/// A Placemark marked as an obstacle by its data or its name.
fn is_obstacle(p: &Placemark) -> bool {
    let named = p.name.as_deref().is_some_and(|n| {
        let n = n.trim().to_ascii_lowercase();
        n.starts_with("obstacle") || n.starts_with("no-fly") || n.starts_with("no fly")
    });
    named || p.children.iter().any(role_obstacle)
}

/// `<Data name="role"><value>obstacle</value></Data>` anywhere below `e`.
fn role_obstacle(e: &Element) -> bool {
    let is_role = e.name == "Data" && e.attrs.get("name").is_some_and(|n| n == "role");
    let value = |c: &Element| {
        c.name == "value" && c.content.as_deref().is_some_and(|v| v.trim() == "obstacle")
    };
    (is_role && e.children.iter().any(value)) || e.children.iter().any(role_obstacle)
}

fn ring(name: &str, loc: &str, r: &LinearRing) -> Result<Vec<LatLon>, AreaError> {
    let pts =
        r.coords.iter().map(|c| latlon(name, loc, c.y, c.x)).collect::<Result<Vec<_>, _>>()?;
    check_ring(name, loc, pts)
}

fn geometry(
    name: &str,
    loc: &str,
    g: &Geometry,
    obstacle: bool,
    raw: &mut RawArea,
) -> Result<(), AreaError> {
    match g {
        Geometry::Polygon(p) => {
            let outer = ring(name, loc, &p.outer)?;
            if obstacle {
                raw.exclude.push(outer);
            } else {
                raw.include.push(outer);
            }
            for (i, hole) in p.inner.iter().enumerate() {
                raw.exclude.push(ring(name, &format!("{loc} (inner boundary {})", i + 1), hole)?);
            }
            Ok(())
        }
        Geometry::Point(p) => {
            if obstacle {
                return Err(AreaError::new(
                    name,
                    Some(loc.to_string()),
                    "a Point can only be a launch point, not an obstacle",
                ));
            }
            raw.homes.push(latlon(name, loc, p.coord.y, p.coord.x)?);
            Ok(())
        }
        Geometry::MultiGeometry(m) => {
            m.geometries.iter().try_for_each(|g| geometry(name, loc, g, obstacle, raw))
        }
        Geometry::LineString(_) | Geometry::LinearRing(_) => Err(AreaError::new(
            name,
            Some(loc.to_string()),
            "a line is not an area: draw the area (and obstacles) as Polygons, launch points as Points",
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIELD: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
  <Placemark><name>field</name><Polygon>
    <outerBoundaryIs><LinearRing><coordinates>
      -78.79,43.00,0 -78.788,43.00,0 -78.788,43.001,0 -78.79,43.001,0 -78.79,43.00,0
    </coordinates></LinearRing></outerBoundaryIs>
    <innerBoundaryIs><LinearRing><coordinates>
      -78.7893,43.0004 -78.7890,43.0004 -78.7890,43.0006 -78.7893,43.0006 -78.7893,43.0004
    </coordinates></LinearRing></innerBoundaryIs>
  </Polygon></Placemark>
  <Folder><Placemark><name>Obstacle: mast</name><Polygon><outerBoundaryIs><LinearRing>
    <coordinates>-78.7884,43.0006 -78.7882,43.0006 -78.7882,43.0007 -78.7884,43.0006</coordinates>
  </LinearRing></outerBoundaryIs></Polygon></Placemark>
  <Placemark><name>tree</name><ExtendedData><Data name="role"><value>obstacle</value></Data></ExtendedData>
    <Polygon><outerBoundaryIs><LinearRing>
    <coordinates>-78.7886,43.0002 -78.7885,43.0002 -78.7885,43.0003 -78.7886,43.0002</coordinates>
  </LinearRing></outerBoundaryIs></Polygon></Placemark></Folder>
  <Placemark><name>launch</name><Point><coordinates>-78.7895,43.0001,0</coordinates></Point></Placemark>
</Document></kml>"#;

    #[test]
    fn polygons_holes_obstacles_and_launch_points() {
        let g = parse_kml("f.kml", FIELD).unwrap();
        assert_eq!(g.include.len(), 1);
        assert_eq!(g.exclude.len(), 3, "the hole, the named and the tagged obstacle");
        assert_eq!(g.homes, vec![LatLon { lat: 43.0001, lon: -78.7895 }]);
    }

    #[test]
    fn bad_kml_says_what_and_where() {
        assert!(
            parse_kml(
                "a.kml",
                "<kml><Placemark><Point><coordinates>x,y</coordinates></Point></Placemark></kml>"
            )
            .unwrap_err()
            .message
            .contains("KML")
        );
        let line = r#"<kml xmlns="http://www.opengis.net/kml/2.2"><Placemark><name>edge</name>
          <LineString><coordinates>0,0 1,1</coordinates></LineString></Placemark></kml>"#;
        let e = parse_kml("b.kml", line).unwrap_err();
        assert_eq!(e.location.as_deref(), Some("Placemark 1 (\"edge\")"));
        let none = r#"<kml xmlns="http://www.opengis.net/kml/2.2"><Placemark><Point>
          <coordinates>0,0</coordinates></Point></Placemark></kml>"#;
        assert!(parse_kml("c.kml", none).unwrap_err().message.contains("no Polygon"));
        let lat = r#"<kml xmlns="http://www.opengis.net/kml/2.2"><Placemark><Polygon><outerBoundaryIs>
          <LinearRing><coordinates>0,95 1,0 1,1 0,95</coordinates></LinearRing></outerBoundaryIs>
          </Polygon></Placemark></kml>"#;
        assert!(parse_kml("d.kml", lat).unwrap_err().message.contains("latitude"));
    }
}
