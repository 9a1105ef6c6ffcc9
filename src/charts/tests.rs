use super::*;

fn sample(t_s: f64, amps: i16) -> SampleRecord {
    SampleRecord {
        t_us: (t_s * 1e6) as u64,
        current_ma: [amps * 1000; 4],
        volts_cv: 1600,
        flags: crate::store::flag::VOLTS_MEASURED,
    }
}

fn leg(seq: u32, from_s: f64, to_s: f64, tag: Option<&str>) -> SegmentRecord {
    SegmentRecord {
        seq,
        t_start_us: (from_s * 1e6) as u64,
        t_end_us: (to_s * 1e6) as u64,
        energy_kj: 1.0,
        distance_m: 10.0,
        turn_deg: 0.0,
        speed_m_s: 5.0,
        tag: tag.map(str::to_string),
        source: None,
        climb_m: None,
    }
}

#[test]
fn a_hole_in_the_log_is_a_gap_and_legs_are_marked() {
    // 10 Hz for 10 s, nothing for 10 s, 10 Hz for 10 s more.
    let samples: Vec<SampleRecord> = (0..100)
        .map(|k| sample(f64::from(k) * 0.1, 5))
        .chain((0..100).map(|k| sample(20.0 + f64::from(k) * 0.1, 6)))
        .collect();
    assert_eq!(sample_runs(&samples).len(), 2);
    let legs = [leg(1, 0.0, 3.0, Some("climb")), leg(2, 3.0, 25.0, None)];
    let svg = power_chart("t", &samples, &legs).unwrap();
    assert!(svg.contains("no samples"));
    // Two power and two energy lines (one per run), not one ramp across the hole.
    let red = svg.matches("stroke=\"#FF0000\"").count();
    let blue = svg.matches("stroke=\"#0000FF\"").count();
    assert_eq!((red, blue), (2, 2), "{red} red, {blue} blue polylines");
    if let Ok(path) = std::env::var("EECPP_CHART_OUT") {
        crate::render::write_picture(std::path::Path::new(&path), &svg).unwrap();
    }
    // A log without holes is one run.
    assert_eq!(sample_runs(&samples[..100]).len(), 1);
}
