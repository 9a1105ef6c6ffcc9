//! Current sensing against a mock I²C bus (exact ADS1115 register traffic)
//! and the simulated ADC (the sampler thread, faults, a full queue, zero
//! calibration, the energy integral).

use eecpp::clock::{Clock, MonotonicClock};
use eecpp::sense::{
    AdcError, Converter, CurrentAdc, Sampler, SenseConfig, Signal, SimAds1115, SimFaults,
    ZeroCalibrator, ZeroError,
};
use eecpp::store::{Totals, flag};
use embedded_hal_mock::eh1::i2c::{Mock as I2cMock, Transaction as T};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

const ADDR: u8 = 0x48;

/// The transactions `ads1x1x` makes for one single-shot read of `mux`
/// (config MUX bits) that is busy for one poll, returning `value`.
fn one_read(config_before: u16, mux_config: u16, value: u16) -> Vec<T> {
    vec![
        // Status: idle (OS set) — not converting.
        T::write_read(ADDR, vec![0x01], config_before.to_be_bytes().to_vec()),
        // Start: OS | MUX | PGA 6.144 V | single-shot | 860 SPS.
        T::write(ADDR, vec![0x01, (mux_config >> 8) as u8, mux_config as u8]),
        // Status: busy (OS clear), then done.
        T::write_read(ADDR, vec![0x01], (mux_config & 0x7fff).to_be_bytes().to_vec()),
        T::write_read(ADDR, vec![0x01], mux_config.to_be_bytes().to_vec()),
        // The conversion register.
        T::write_read(ADDR, vec![0x00], value.to_be_bytes().to_vec()),
    ]
}

#[test]
fn exact_ads1115_register_traffic() {
    let mut ex = vec![
        // Data rate 860 SPS: DR = 111 on the power-on config 0x8583.
        T::write(ADDR, vec![0x01, 0x85, 0xE3]),
        // Full scale ±6.144 V: PGA = 000.
        T::write(ADDR, vec![0x01, 0x81, 0xE3]),
    ];
    // A0..A3 single-ended are MUX 100..111.
    ex.extend(one_read(0x8583, 0xC1E3, 0x4000));
    ex.extend(one_read(0xC1E3, 0xD1E3, 0x3000));
    ex.extend(one_read(0xD1E3, 0xE1E3, 0x2000));
    ex.extend(one_read(0xE1E3, 0xF1E3, 0x1000));
    let mut mock = I2cMock::new(&ex);
    let cfg = SenseConfig::default();
    let mut adc = CurrentAdc::new(mock.clone(), &cfg).map_err(|(e, _)| e).unwrap();
    let raw = adc.scan(&mut || {}).unwrap();
    assert_eq!(raw, [0x4000, 0x3000, 0x2000, 0x1000]);
    mock.done();
    // 0x4000 counts at ±6.144 V is 3.072 V; an ACS712-20A at 5 V idles at 2.5 V, 0.1 V/A.
    let conv = Converter::new(&cfg, None);
    let amps = conv.amps(raw);
    assert!((amps[0] - 5.72).abs() < 1e-9, "{amps:?}");
    assert!((amps[1] - (0x3000 as f64 * 6.144 / 32768.0 - 2.5) / 0.1).abs() < 1e-9);
    let rec = conv.record(0, raw, Some(22.0), false);
    assert_eq!(rec.current_ma[0], 5720);
    // 0x1000 counts = 0.768 V: in range; the battery voltage came from the autopilot.
    assert_eq!(rec.flags, flag::VOLTS_MEASURED);
}

#[test]
fn a_missing_device_is_a_clear_error() {
    let ex = vec![T::write(ADDR, vec![0x01, 0x85, 0xE3]).with_error(
        embedded_hal::i2c::ErrorKind::NoAcknowledge(
            embedded_hal::i2c::NoAcknowledgeSource::Address,
        ),
    )];
    let mut mock = I2cMock::new(&ex);
    let err = CurrentAdc::new(mock.clone(), &SenseConfig::default()).err().map(|(e, _)| e).unwrap();
    assert_eq!(err, AdcError::NoAcknowledge);
    assert!(err.to_string().contains("is it wired"));
    mock.done();
}

fn sim(
    signal: Signal,
    faults: Arc<SimFaults>,
    clock: Arc<dyn Clock>,
) -> impl FnMut() -> Result<SimAds1115, String> + Send {
    move || Ok(SimAds1115::new(ADDR, signal.clone(), clock.clone(), faults.clone(), 1))
}

fn constant(volts: [f64; 4]) -> Signal {
    Arc::new(move |ch, _t| volts[ch])
}

fn collect(s: &Sampler, for_ms: u64) -> Vec<eecpp::sense::RawScan> {
    let end = Instant::now() + Duration::from_millis(for_ms);
    let mut out = Vec::new();
    while Instant::now() < end {
        if let Ok(b) = s.rx.recv_timeout(Duration::from_millis(20)) {
            out.extend(b);
        }
    }
    out
}

#[test]
fn sampler_thread_scans_stamps_and_survives_faults() {
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let faults = Arc::new(SimFaults::default());
    let cfg = SenseConfig { batch_scans: 8, ..SenseConfig::default() };
    let volts = [2.6, 2.7, 2.8, 2.9];
    // A 100 µs status poll paces the scans like a real bus would.
    let s = Sampler::spawn(
        sim(constant(volts), faults.clone(), clock.clone()),
        cfg.clone(),
        clock.clone(),
        Duration::from_micros(100),
    )
    .unwrap();
    let scans = collect(&s, 150);
    assert!(scans.len() > 50, "only {} scans", scans.len());
    assert!(scans.windows(2).all(|w| w[1].t > w[0].t), "timestamps must increase");
    let conv = Converter::new(&cfg, None);
    let a = conv.amps(scans[0].raw);
    for k in 0..4 {
        assert!((a[k] - (k + 1) as f64).abs() < 0.01, "{a:?}");
    }
    assert_eq!(s.stats.report().dropped_batches, 0, "the reader keeps up");
    assert!(!scans.iter().any(|x| x.gap_before));
    // A burst of NACKs: counted, the bus reopened, the next scan marked as after a gap.
    faults.nack_next.store(3, Ordering::SeqCst);
    let after = collect(&s, 200);
    assert!(after.iter().any(|x| x.gap_before), "no gap marked after the fault");
    assert!(after.len() > 20, "sampling did not resume");
    // Unplugged for a while, then back.
    faults.absent.store(true, Ordering::SeqCst);
    std::thread::sleep(Duration::from_millis(150));
    let during = s.stats.report();
    faults.absent.store(false, Ordering::SeqCst);
    let back = collect(&s, 1500);
    assert!(!back.is_empty() && back[0].gap_before || back.iter().any(|x| x.gap_before));
    let r = s.stop();
    assert!(r.faults >= during.faults && during.faults >= 2, "{r:?}");
    assert!(r.reconnects >= 1);
    assert!(r.last_fault.unwrap().contains("did not answer"));
}

#[test]
fn a_full_queue_drops_batches_without_blocking() {
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let cfg = SenseConfig { batch_scans: 4, queue_batches: 2, ..SenseConfig::default() };
    let s = Sampler::spawn(
        sim(constant([2.5; 4]), Arc::new(SimFaults::default()), clock.clone()),
        cfg,
        clock,
        Duration::ZERO,
    )
    .unwrap();
    // Nobody reads for a while: the sampler keeps scanning and drops batches.
    std::thread::sleep(Duration::from_millis(100));
    let mid = s.stats.report();
    assert!(mid.dropped_batches > 0 && mid.scans > mid.dropped_scans, "{mid:?}");
    // What is read afterwards shows the loss as a gap.
    let scans = collect(&s, 100);
    assert!(scans.iter().any(|x| x.gap_before));
    s.stop();
}

#[test]
fn zero_calibration_on_the_simulated_adc() {
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let cfg = SenseConfig {
        zero: eecpp::sense::ZeroConfig { window_s: 0.2, ..Default::default() },
        ..SenseConfig::default()
    };
    let calibrate = |signal: Signal| -> Result<_, ZeroError> {
        let s = Sampler::spawn(
            sim(signal, Arc::new(SimFaults::default()), clock.clone()),
            cfg.clone(),
            clock.clone(),
            Duration::ZERO,
        )
        .unwrap();
        let conv = Converter::new(&cfg, None);
        let mut cal = ZeroCalibrator::new(cfg.zero.clone(), *conv.sensor(), None);
        loop {
            let b = s.rx.recv_timeout(Duration::from_secs(2)).expect("scans arrive");
            for scan in b {
                let v = scan.raw.map(|r| conv.sensor_volts(r));
                if let Some(r) = cal.push(scan.t, v, 0) {
                    s.stop();
                    return r;
                }
            }
        }
    };
    // Idle: offsets a little off mid-supply, tiny noise.
    let idle: Signal = Arc::new(|ch, t| {
        2.48 + 0.01 * ch as f64 + 0.002 * ((t.as_micros() % 7) as f64 - 3.0) / 3.0
    });
    let z = calibrate(idle).unwrap();
    assert!((z.volts[0] - 2.48).abs() < 0.002 && (z.volts[3] - 2.51).abs() < 0.002, "{z:?}");
    // Motors spinning: ±0.5 A of ripple.
    let spinning: Signal =
        Arc::new(|_, t| 2.5 + 0.05 * ((t.as_micros() / 300) % 2) as f64 * 2.0 - 0.05);
    assert!(matches!(calibrate(spinning), Err(ZeroError::TooNoisy { .. })));
}

#[test]
fn energy_is_the_trapezoid_integral_of_v_times_sum_i() {
    // Currents ramp linearly from 0 to 10 A per motor over 10 s at 22 V:
    // P ramps from 0 to 880 W, E = 4.4 kJ exactly.
    let cfg = SenseConfig::default();
    let conv = Converter::new(&cfg, None);
    let mut totals = Totals::default();
    for k in 0..=10_000u64 {
        let t = k as f64 / 1000.0;
        let volts = 2.5 + 0.1 * t; // 1 A per second per channel
        let raw = ((volts / 6.144) * 32768.0).round() as i16;
        let r = conv.record(k * 1000, [raw; 4], Some(22.0), false);
        totals.add(&r);
    }
    // Quantisation (ADC counts, mA) limits agreement to about 0.1 %.
    assert!((totals.energy_kj - 4.4).abs() < 0.005, "{}", totals.energy_kj);
    assert!((totals.duration_s - 10.0).abs() < 1e-9);
}
