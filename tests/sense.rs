//! Current sensing against a mock I²C bus (exact ADS1115 register traffic)
//! and the simulated ADC (the sampler thread, faults, a full queue, zero
//! calibration, the energy integral).

use eecpp::clock::{Clock, MonotonicClock};
use eecpp::sense::{
    AdcError, Converter, CurrentAdc, Sampler, SenseConfig, Signal, SimAds1115, SimBus, SimFaults,
    SupplyAdcConfig, ZeroCalibrator, ZeroError,
};
use eecpp::store::{Totals, flag};
use embedded_hal_mock::eh1::i2c::{Mock as I2cMock, Transaction as T};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

const ADDR: u8 = 0x48;

/// The transactions `ads1x1x` makes for one single-shot read of `mux`
/// (config MUX bits) that is busy for one poll, returning `value`.
fn one_read(config_before: u16, mux_config: u16, value: u16) -> Vec<T> {
    one_read_at(ADDR, config_before, mux_config, value)
}

fn one_read_at(addr: u8, config_before: u16, mux_config: u16, value: u16) -> Vec<T> {
    vec![
        // Status: idle (OS set) — not converting.
        T::write_read(addr, vec![0x01], config_before.to_be_bytes().to_vec()),
        // Start: OS | MUX | PGA | single-shot | DR.
        T::write(addr, vec![0x01, (mux_config >> 8) as u8, mux_config as u8]),
        // Status: busy (OS clear), then done.
        T::write_read(addr, vec![0x01], (mux_config & 0x7fff).to_be_bytes().to_vec()),
        T::write_read(addr, vec![0x01], mux_config.to_be_bytes().to_vec()),
        // The conversion register.
        T::write_read(addr, vec![0x00], value.to_be_bytes().to_vec()),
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
    let amps = conv.amps(raw, None);
    assert!((amps[0] - 5.72).abs() < 1e-9, "{amps:?}");
    assert!((amps[1] - (0x3000 as f64 * 6.144 / 32768.0 - 2.5) / 0.1).abs() < 1e-9);
    let rec = conv.record(0, raw, None, Some(22.0), 0);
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
    let a = conv.amps(scans[0].raw, scans[0].supply_v);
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

/// The real clock plus a jump the test adds: to the sampler, a computer
/// that froze for that long between two scans.
struct FrozenFor {
    base: Arc<dyn Clock>,
    extra_us: AtomicU64,
}

impl Clock for FrozenFor {
    fn now(&self) -> Duration {
        self.base.now() + Duration::from_micros(self.extra_us.load(Ordering::SeqCst))
    }
}

#[test]
fn a_stalled_sampler_marks_the_scan_after_the_hole() {
    let clock = Arc::new(FrozenFor { base: MonotonicClock::new(), extra_us: AtomicU64::new(0) });
    let cfg = SenseConfig { batch_scans: 4, ..SenseConfig::default() };
    let limit = eecpp::sense::stall_limit(cfg.data_rate_sps);
    assert_eq!(limit, Duration::from_millis(500), "860 SPS: the half-second floor");
    let s = Sampler::spawn(
        sim(constant([2.5; 4]), Arc::new(SimFaults::default()), clock.clone()),
        cfg,
        clock.clone(),
        Duration::from_micros(100),
    )
    .unwrap();
    let marked = |v: &[eecpp::sense::RawScan]| v.iter().filter(|x| x.stalled_before).count();
    let before = collect(&s, 100);
    assert!(!before.is_empty() && marked(&before) == 0, "no stall yet");
    // Just under the limit: one unbroken record.
    clock.extra_us.fetch_add(limit.as_micros() as u64 / 2, Ordering::SeqCst);
    let short = collect(&s, 100);
    assert_eq!(marked(&short), 0, "a quarter-second hitch is no stall");
    // Past it: the first scan after the hole carries the stall mark, once;
    // no scan was lost, so none is marked as after a gap.
    clock.extra_us.fetch_add(2 * limit.as_micros() as u64, Ordering::SeqCst);
    let after = collect(&s, 100);
    assert_eq!(marked(&after), 1, "one mark for one stall");
    assert!(!after.iter().chain(&short).any(|x| x.gap_before), "a stall loses no scan");
    let r = s.stop();
    assert_eq!(r.stalls, 1, "{r:?}");
    assert_eq!(r.faults, 0, "a stall is not a device fault");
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
                if let Some(r) = cal.push(scan.t, v, scan.supply_v, 0) {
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
        let r = conv.record(k * 1000, [raw; 4], None, Some(22.0), 0);
        totals.add(&r);
    }
    // Quantisation (ADC counts, mA) limits agreement to about 0.1 %.
    assert!((totals.energy_kj - 4.4).abs() < 0.005, "{}", totals.energy_kj);
    assert!((totals.duration_s - 10.0).abs() < 1e-9);
}

#[test]
fn the_supply_adc_reads_its_own_address_and_input() {
    // A second ADS1115 at 0x49, ±4.096 V (PGA 001), supply on A2 through a
    // 1:1 divider: MUX 110. Its traffic goes to 0x49 only.
    let mut ex =
        vec![T::write(0x49, vec![0x01, 0x85, 0xE3]), T::write(0x49, vec![0x01, 0x83, 0xE3])];
    ex.extend(one_read_at(0x49, 0x83E3, 0xE3E3, 0x4E20));
    let mut mock = I2cMock::new(&ex);
    let sa =
        SupplyAdcConfig { channel: 2, divider: 0.5, full_scale_v: 4.096, ..Default::default() };
    let mut adc = CurrentAdc::open(mock.clone(), sa.address, 860, sa.full_scale_v)
        .map_err(|(e, _)| e)
        .unwrap();
    let raw = adc.read(2, &mut || {}).unwrap();
    mock.done();
    // 0x4E20 = 20000 counts of 0.125 mV = 2.5 V at the ADC = 5.0 V of supply.
    assert!((sa.volts(raw) - 5.0).abs() < 1e-12, "{}", sa.volts(raw));
}

/// A current ADC whose ACS712 outputs follow a shared supply (ratiometric)
/// and a supply ADC reading that supply, on one simulated bus.
fn ratiometric_bus(
    supply: Arc<AtomicU64>,
    amps: Arc<AtomicU64>,
    with_supply_adc: bool,
    clock: Arc<dyn Clock>,
) -> impl FnMut() -> Result<SimBus, String> + Send {
    move || {
        let (s1, a1, s2) = (supply.clone(), amps.clone(), supply.clone());
        let sensor: Signal = Arc::new(move |ch, _| {
            let vs = f64::from_bits(s1.load(Ordering::Relaxed));
            let i = f64::from_bits(a1.load(Ordering::Relaxed)) + ch as f64;
            vs / 2.0 + i * 0.1 * vs / 5.0
        });
        let rail: Signal = Arc::new(move |_, _| f64::from_bits(s2.load(Ordering::Relaxed)));
        let f = Arc::new(SimFaults::default());
        let mut devices = vec![SimAds1115::new(0x48, sensor, clock.clone(), f.clone(), 1)];
        if with_supply_adc {
            devices.push(SimAds1115::new(0x49, rail, clock.clone(), f, 1));
        }
        Ok(SimBus::new(devices))
    }
}

#[test]
fn a_measured_supply_corrects_sensitivity_and_zero() {
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let supply = Arc::new(AtomicU64::new(5.0f64.to_bits()));
    let amps = Arc::new(AtomicU64::new(0.0f64.to_bits()));
    let cfg = SenseConfig {
        batch_scans: 8,
        supply_adc: Some(SupplyAdcConfig { every_scans: 4, ..Default::default() }),
        zero: eecpp::sense::ZeroConfig { window_s: 0.1, ..Default::default() },
        ..SenseConfig::default()
    };
    let s = Sampler::spawn(
        ratiometric_bus(supply.clone(), amps.clone(), true, clock.clone()),
        cfg.clone(),
        clock.clone(),
        Duration::from_micros(20),
    )
    .unwrap();
    // Zero calibration at 5.0 V with channel k carrying k amps of offset current.
    let mut conv = Converter::new(&cfg, None);
    let mut cal = ZeroCalibrator::new(cfg.zero.clone(), *conv.sensor(), None);
    let zero = 'cal: loop {
        for scan in s.rx.recv_timeout(Duration::from_secs(2)).expect("scans arrive") {
            let v = scan.raw.map(|r| conv.sensor_volts(r));
            if let Some(r) = cal.push(scan.t, v, scan.supply_v, 0) {
                break 'cal r.unwrap();
            }
        }
    };
    assert!((zero.supply_v.unwrap() - 5.0).abs() < 0.001, "{zero:?}");
    conv.set_zero(zero);
    // The 5 V rail sags to 4.75 V while 10 A flows: sensitivity and zero both drop 5 %.
    supply.store(4.75f64.to_bits(), Ordering::Relaxed);
    amps.store(10.0f64.to_bits(), Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(30));
    let _ = collect(&s, 30);
    let scans = collect(&s, 50);
    let r = s.stats.report();
    let last = scans.last().expect("scans after the sag");
    assert!((last.supply_v.unwrap() - 4.75).abs() < 0.001, "{:?}", last.supply_v);
    assert!((r.supply_v.unwrap() - 4.75).abs() < 0.001 && r.supply_faults == 0, "{r:?}");
    // A broken supply wire reads 2 V: not believed, reported, the configured supply used.
    supply.store(2.0f64.to_bits(), Ordering::Relaxed);
    let _ = collect(&s, 50);
    let broken = collect(&s, 80);
    let rb = s.stop();
    assert!(broken.last().is_some_and(|x| x.supply_v.is_none()), "{rb:?}");
    assert!(rb.supply_v.is_none() && rb.supply_faults > 0, "{rb:?}");
    assert!(rb.last_fault.as_deref().is_some_and(|f| f.contains("outside 4–6 V")), "{rb:?}");
    let measured = conv.amps(last.raw, last.supply_v);
    let assumed = conv.amps(last.raw, None);
    for k in 0..4 {
        // Channel k: 10 A more than at calibration.
        assert!((measured[k] - 10.0).abs() < 0.01, "with the supply ADC: {measured:?}");
        assert!((assumed[k] - 10.0).abs() > 1.0, "the correction matters: {assumed:?}");
    }
}

#[test]
fn a_missing_supply_adc_costs_only_the_correction() {
    let clock: Arc<dyn Clock> = MonotonicClock::new();
    let cfg = SenseConfig {
        batch_scans: 8,
        supply_adc: Some(SupplyAdcConfig { every_scans: 4, ..Default::default() }),
        ..SenseConfig::default()
    };
    let s = Sampler::spawn(
        ratiometric_bus(
            Arc::new(AtomicU64::new(5.0f64.to_bits())),
            Arc::new(AtomicU64::new(2.0f64.to_bits())),
            false,
            clock.clone(),
        ),
        cfg.clone(),
        clock,
        Duration::from_micros(100),
    )
    .unwrap();
    let scans = collect(&s, 300);
    let r = s.stop();
    assert!(scans.len() > 50, "currents keep coming: {}", scans.len());
    assert!(scans.iter().all(|x| x.supply_v.is_none()));
    assert_eq!(r.dropped_batches, 0, "{r:?}");
    assert!(!scans.iter().any(|x| x.gap_before), "{r:?}");
    // Retried with backoff (after 4, 8, … up to 256 scans), not on every scan.
    let bound = 2 + (r.scans as f64 / 4.0).log2().ceil() as u64 + r.scans / 256;
    assert!(r.supply_faults >= 2 && r.supply_faults <= bound && r.faults == 0, "{r:?}");
    assert!(r.last_fault.unwrap().contains("supply ADS1115 at 0x49"));
    let a = Converter::new(&cfg, None).amps(scans[0].raw, None);
    assert!((a[0] - 2.0).abs() < 0.01, "{a:?}");
}
