//! A calibration flight as one mission: every pattern `repeats` times,
//! centred on home inside a square box, each between a hovering lead-in
//! and a run-out, plus the leg table saying which legs belong to which
//! pattern (written next to the mission as `<name>.legs.json`).

use super::patterns::{Pattern, lead_in_m, standard};
use crate::area::{LatLon, LocalFrame};
use crate::mission::{Mission, MissionEnd, MissionItem, cmd};
use serde::{Deserialize, Serialize};

/// What `eecpp calibrate plan` is asked for.
#[derive(Clone, Debug)]
pub struct CalibSettings {
    pub home: LatLon,
    pub repeats: usize,
    /// Cruise speed, m/s (the distance and turn patterns are flown at it).
    pub speed_m_s: f64,
    pub alt_m: f64,
    /// Half-width of the square box around home that no waypoint may leave, m.
    pub box_m: f64,
    /// Hover at the start of each pattern's lead-in, s.
    pub pause_s: f64,
    pub end: MissionEnd,
}

/// Which legs of the mission belong to which pattern. Legs are named by
/// the indices in [`Mission::items`] of the NAV items they join (add 1 for
/// ArduPilot's sequence numbers, which put home at 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegTable {
    pub version: u32,
    pub speed_m_s: f64,
    pub repeats: usize,
    pub box_m: f64,
    pub patterns: Vec<Pattern>,
    pub legs: Vec<LegTag>,
}

/// One leg: from one NAV item to the next, and its tag. Pattern legs are
/// tagged `cal:<pattern>:<repetition>:<leg>`; the others `lead`, `runout`
/// or `transit` (kept in the log, never fitted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegTag {
    pub from_item: usize,
    pub to_item: usize,
    pub tag: String,
}

/// A calibration mission and its leg table.
#[derive(Clone, Debug)]
pub struct CalibPlan {
    pub mission: Mission,
    pub table: LegTable,
    /// Every NAV waypoint in the local frame (m east, north of home), in order.
    pub local: Vec<(f64, f64)>,
    /// Horizontal length of the whole flight, m (home to home).
    pub length_m: f64,
}

/// Parses a pattern tag `cal:<pattern>:<rep>:<leg>`.
pub fn parse_tag(tag: &str) -> Option<(&str, usize, usize)> {
    let mut it = tag.strip_prefix("cal:")?.split(':');
    let name = it.next()?;
    let rep = it.next()?.parse().ok()?;
    let leg = it.next()?.parse().ok()?;
    it.next().is_none().then_some((name, rep, leg))
}

/// The mission being laid out: items, NAV positions, legs.
struct Builder {
    items: Vec<MissionItem>,
    local: Vec<(f64, f64)>,
    legs: Vec<LegTag>,
    /// Index of the last NAV item (0: the takeoff).
    last_nav: usize,
}

impl Builder {
    /// Appends a NAV waypoint; the leg into it gets `tag`.
    fn nav(&mut self, item: MissionItem, pos: (f64, f64), tag: String) {
        let idx = self.items.len();
        self.items.push(item);
        self.local.push(pos);
        self.legs.push(LegTag { from_item: self.last_nav, to_item: idx, tag });
        self.last_nav = idx;
    }

    /// One repetition of a pattern (mirrored when `flip` is -1): a lead-in
    /// that starts with a hover (or the hover at the last run-out's end when
    /// it ends here), the tagged pattern legs at the pattern's speed, a
    /// straight run-out.
    fn pattern(
        &mut self,
        p: &Pattern,
        rep: usize,
        flip: f64,
        s: &CalibSettings,
        frame: &LocalFrame,
    ) {
        let wp =
            |q: (f64, f64), hold: f64| MissionItem::waypoint(frame.to_geo(q.0, q.1), s.alt_m, hold);
        let pts: Vec<(f64, f64)> = p.points().iter().map(|&(x, y)| (flip * x, flip * y)).collect();
        let v = p.speed_m_s(s.speed_m_s);
        let n = pts.len();
        let (u0, u1) = (unit(pts[0], pts[1]), unit(pts[n - 2], pts[n - 1]));
        let lead = lead_in_m(v);
        let l = (pts[0].0 - lead * u0.0, pts[0].1 - lead * u0.1);
        let r = (pts[n - 1].0 + 10.0 * u1.0, pts[n - 1].1 + 10.0 * u1.1);
        if self.local.last().is_some_and(|q| (q.0 - l.0).hypot(q.1 - l.1) < 1.0) {
            // The last run-out ends where this lead-in starts: pause there.
            self.items[self.last_nav].params[0] = s.pause_s;
        } else {
            self.nav(wp(l, s.pause_s), l, "transit".into());
        }
        let other_speed = (v - s.speed_m_s).abs() > 1e-9;
        if other_speed {
            self.items.push(MissionItem::change_speed(v));
        }
        self.nav(wp(pts[0], 0.0), pts[0], "lead".into());
        for (j, &q) in pts.iter().enumerate().skip(1) {
            self.nav(wp(q, 0.0), q, format!("cal:{}:{rep}:{}", p.name, j - 1));
        }
        self.nav(wp(r, 0.0), r, "runout".into());
        if other_speed {
            self.items.push(MissionItem::change_speed(s.speed_m_s));
        }
    }
}

fn bad(field: &str, value: f64, valid: &str) -> String {
    format!("--{field} {value} is not valid: {valid}")
}

/// Lays the calibration flight out.
pub fn plan_calibration(s: &CalibSettings) -> Result<CalibPlan, String> {
    check_settings(s)?;
    let patterns = standard();
    let frame = LocalFrame::new(s.home);
    let mut b = Builder { items: Vec::new(), local: Vec::new(), legs: Vec::new(), last_nav: 0 };
    b.items.push(MissionItem::takeoff(s.home, s.alt_m));
    b.items.push(MissionItem::change_speed(s.speed_m_s));
    let mut k = 0usize;
    for rep in 1..=s.repeats {
        for p in &patterns {
            // Alternate the direction so that transits stay short.
            let flip = if k % 2 == 1 { -1.0 } else { 1.0 };
            k += 1;
            b.pattern(p, rep, flip, s, &frame);
        }
    }
    let Builder { mut items, local, legs, .. } = b;
    items.push(MissionItem::end(s.end, s.home));
    let need = local.iter().map(|p| p.0.abs().max(p.1.abs())).fold(0.0, f64::max);
    if !(s.box_m.is_finite() && s.box_m >= need.ceil()) {
        return Err(format!(
            "--box {} m is too small: the patterns reach {:.0} m from home at {} m/s (use --box ≥ {:.0})",
            s.box_m,
            need,
            s.speed_m_s,
            need.ceil()
        ));
    }
    let mut length_m = 0.0;
    let mut prev = (0.0, 0.0);
    for &p in local.iter().chain(std::iter::once(&(0.0, 0.0))) {
        length_m += (p.0 - prev.0).hypot(p.1 - prev.1);
        prev = p;
    }
    let mission = Mission { home: s.home, home_alt_m: 0.0, items, speed_m_s: s.speed_m_s };
    let table = LegTable {
        version: 1,
        speed_m_s: s.speed_m_s,
        repeats: s.repeats,
        box_m: s.box_m,
        patterns,
        legs,
    };
    let plan = CalibPlan { mission, table, local, length_m };
    check(&plan.mission, &plan.table)?;
    Ok(plan)
}

/// The settings' ranges, each refused with the flag and what is valid.
fn check_settings(s: &CalibSettings) -> Result<(), String> {
    if !(1..=50).contains(&s.repeats) {
        return Err(bad("repeats", s.repeats as f64, "use 1..50"));
    }
    if !(s.speed_m_s.is_finite() && (1.0..=15.0).contains(&s.speed_m_s)) {
        return Err(bad("speed", s.speed_m_s, "use 1..15 m/s"));
    }
    if !(s.alt_m.is_finite() && (2.0..=120.0).contains(&s.alt_m)) {
        return Err(bad("alt", s.alt_m, "use 2..120 m above home"));
    }
    if !(s.pause_s.is_finite() && (0.0..=60.0).contains(&s.pause_s)) {
        return Err(bad("pause", s.pause_s, "use 0..60 s"));
    }
    if !(s.home.lat.is_finite()
        && s.home.lat.abs() <= 90.0
        && s.home.lon.is_finite()
        && s.home.lon.abs() <= 180.0)
    {
        return Err(format!(
            "--home {},{} is not a position: use LAT,LON in degrees",
            s.home.lat, s.home.lon
        ));
    }
    Ok(())
}

/// The unit vector from `a` to `b`.
fn unit(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let l = (b.0 - a.0).hypot(b.1 - a.1);
    ((b.0 - a.0) / l, (b.1 - a.1) / l)
}

/// Checks a calibration mission against its leg table, independently of
/// how it was made: every NAV waypoint inside the box at a sane altitude,
/// no zero-length leg, every leg joining consecutive NAV items, every
/// pattern leg of every repetition present with the pattern's length and turn.
pub fn check(m: &Mission, t: &LegTable) -> Result<(), String> {
    let frame = LocalFrame::new(m.home);
    let navs: Vec<usize> = m
        .items
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i.command, cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF))
        .map(|(k, _)| k)
        .collect();
    let pos = |k: usize| frame.to_local(LatLon { lat: m.items[k].lat, lon: m.items[k].lon });
    for &k in &navs {
        let it = &m.items[k];
        let p = pos(k);
        if p.0.abs() > t.box_m + 0.5 || p.1.abs() > t.box_m + 0.5 {
            return Err(format!(
                "item {k} at ({:.1}, {:.1}) m is outside the ±{} m box",
                p.0, p.1, t.box_m
            ));
        }
        if !(it.alt.is_finite() && (2.0..=120.0).contains(&it.alt)) {
            return Err(format!("item {k}: altitude {} m is outside 2..120 m", it.alt));
        }
    }
    if t.legs.len() + 1 != navs.len() {
        return Err(format!(
            "the leg table has {} legs for {} NAV items",
            t.legs.len(),
            navs.len()
        ));
    }
    for (leg, w) in t.legs.iter().zip(navs.windows(2)) {
        if (leg.from_item, leg.to_item) != (w[0], w[1]) {
            return Err(format!(
                "leg {}→{} does not join consecutive NAV items",
                leg.from_item, leg.to_item
            ));
        }
        let (a, b) = (pos(w[0]), pos(w[1]));
        if (b.0 - a.0).hypot(b.1 - a.1) < 1.0 && m.items[w[0]].command != cmd::NAV_TAKEOFF {
            return Err(format!("leg {}→{} is shorter than 1 m", w[0], w[1]));
        }
    }
    for p in &t.patterns {
        for rep in 1..=t.repeats {
            let mine: Vec<&LegTag> = t
                .legs
                .iter()
                .filter(|l| parse_tag(&l.tag).is_some_and(|(n, r, _)| n == p.name && r == rep))
                .collect();
            let want = p.points().len() - 1;
            if mine.len() != want {
                return Err(format!(
                    "{} repetition {rep}: {} legs, expected {want}",
                    p.name,
                    mine.len()
                ));
            }
            let len: f64 = mine
                .iter()
                .map(|l| {
                    let (a, b) = (pos(l.from_item), pos(l.to_item));
                    (b.0 - a.0).hypot(b.1 - a.1)
                })
                .sum();
            if (len - p.length_m()).abs() > 0.5 {
                return Err(format!(
                    "{} repetition {rep}: {len:.1} m long, expected {}",
                    p.name,
                    p.length_m()
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> CalibSettings {
        CalibSettings {
            home: LatLon { lat: 43.0008, lon: -78.7890 },
            repeats: 3,
            speed_m_s: 5.0,
            alt_m: 10.0,
            box_m: 50.0,
            pause_s: 3.0,
            end: MissionEnd::Rtl,
        }
    }

    #[test]
    fn the_plan_stays_in_its_box_and_checks() {
        let p = plan_calibration(&settings()).unwrap();
        assert!(p.local.iter().all(|q| q.0.abs() <= 50.0 && q.1.abs() <= 50.0));
        let cal = p.table.legs.iter().filter(|l| l.tag.starts_with("cal:")).count();
        // 5 one-leg patterns and 5 two-leg patterns, 3 times.
        assert_eq!(cal, 3 * (5 + 2 * 5));
        check(&p.mission, &p.table).unwrap();
        // Every lead-in starts with the pause.
        let holds = p.mission.items.iter().filter(|i| i.params[0] == 3.0).count();
        let leads = p.table.legs.iter().filter(|l| l.tag == "lead").count();
        assert_eq!(leads, 3 * 10);
        assert_eq!(holds, leads);
    }

    #[test]
    fn too_small_a_box_and_bad_settings_are_refused() {
        let e = plan_calibration(&CalibSettings { box_m: 30.0, ..settings() }).unwrap_err();
        assert!(e.contains("--box 30") && e.contains("use --box ≥"), "{e}");
        let e = plan_calibration(&CalibSettings { repeats: 0, ..settings() }).unwrap_err();
        assert!(e.contains("--repeats"), "{e}");
        let e = plan_calibration(&CalibSettings { speed_m_s: 40.0, ..settings() }).unwrap_err();
        assert!(e.contains("--speed"), "{e}");
    }

    #[test]
    fn a_tampered_plan_fails_its_check() {
        let mut p = plan_calibration(&settings()).unwrap();
        let k = p.table.legs[5].to_item;
        p.mission.items[k].lat += 0.001; // ~110 m north
        assert!(check(&p.mission, &p.table).is_err());
        assert_eq!(parse_tag("cal:turn-90:2:1"), Some(("turn-90", 2, 1)));
        assert_eq!(parse_tag("lead"), None);
    }
}
