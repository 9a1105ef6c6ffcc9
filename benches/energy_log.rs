//! The energy-log benchmark: ingest rate and bytes per sample for a 30-minute
//! flight at 860 scans/s (1.55 M samples, made durable every 0.5 s of flight
//! time as in flight), and the CPU cost of one 4-channel scan — driver,
//! conversion, integration — with the I²C bus answering instantly (the
//! simulated ADS1115), i.e. excluding bus wait. `cargo bench --bench energy_log`.

use eecpp::clock::{Clock, ManualClock};
use eecpp::energy::EnergyModel;
use eecpp::sense::{
    Converter, CurrentAdc, SenseConfig, SimAds1115, SimBus, SimFaults, SupplyAdcConfig,
};
use eecpp::store::{SampleRecord, Store, StoreConfig, Totals};
use embedded_hal_bus::i2c::RcDevice;
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn main() {
    let dir = std::env::temp_dir().join(format!("eecpp-bench-log-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (store, _) = Store::open(StoreConfig::new(&dir)).expect("store opens");
    let n: u64 = 30 * 60 * 860;
    let started = Instant::now();
    let mut w = store.begin_flight(EnergyModel::PAPER, "benchmark").expect("flight opens");
    for k in 0..n {
        let x = k as f64;
        let s = SampleRecord::new(
            k * 1_000_000 / 860,
            [9.0 + (x * 0.01).sin(), 9.5, 10.0, 8.5 + (x * 0.002).cos()],
            22.2,
            0,
        );
        w.push(s).expect("sample stored");
    }
    let meta = w.close(&store).expect("flight closes");
    let secs = started.elapsed().as_secs_f64();
    let log_bytes = meta.bytes;
    let all = store.bytes_on_disk();
    println!(
        "ingest: {n} samples (30 min at 860/s) in {secs:.2} s = {:.0} samples/s",
        n as f64 / secs
    );
    println!(
        "on disk: flight log {log_bytes} B = {:.2} B/sample; with the sled index {all} B = {:.2} B/sample",
        log_bytes as f64 / n as f64,
        all as f64 / n as f64
    );
    let t = Instant::now();
    drop(store);
    let (store, _) = Store::open(StoreConfig::new(&dir)).expect("reopens");
    let data = store.read_flight(meta.id).expect("reads back");
    println!(
        "reopen + read back: {:.2} s, {} samples",
        t.elapsed().as_secs_f64(),
        data.samples.len()
    );
    let _ = std::fs::remove_dir_all(&dir);

    // CPU per scan, the bus answering at once: on the shared-bus handle the
    // sampler uses, without and with a supply ADC read every 64 scans.
    for with_supply in [false, true] {
        let clock = ManualClock::new();
        let clock_dyn: Arc<dyn Clock> = clock.clone();
        let faults = Arc::new(SimFaults::default());
        let signal: eecpp::sense::Signal =
            Arc::new(|ch, t| 2.5 + 0.05 * ch as f64 + 1e-7 * t.as_micros() as f64 % 0.1);
        let rail: eecpp::sense::Signal = Arc::new(|_, _| 4.9);
        let mut devices = vec![SimAds1115::new(0x48, signal, clock_dyn.clone(), faults.clone(), 0)];
        if with_supply {
            devices.push(SimAds1115::new(0x49, rail, clock_dyn, faults.clone(), 0));
        }
        let bus = Rc::new(RefCell::new(SimBus::new(devices)));
        let cfg = SenseConfig::default();
        let sa = SupplyAdcConfig::default();
        let mut adc =
            CurrentAdc::new(RcDevice::new(bus.clone()), &cfg).map_err(|(e, _)| e).expect("adc");
        let mut supply_adc = with_supply.then(|| {
            CurrentAdc::open(RcDevice::new(bus.clone()), sa.address, 860, sa.full_scale_v)
                .map_err(|(e, _)| e)
                .expect("supply adc")
        });
        let conv = Converter::new(&cfg, None);
        let mut totals = Totals::default();
        let mut supply = None;
        let scans = 200_000u64;
        let tx0 = faults.transactions.load(std::sync::atomic::Ordering::Relaxed);
        let t = Instant::now();
        for k in 0..scans {
            clock.advance(Duration::from_micros(1163));
            let raw = adc.scan(&mut || {}).expect("scan");
            if let Some(s) = supply_adc.as_mut()
                && k % u64::from(sa.every_scans) == 0
            {
                supply = Some(sa.volts(s.read(0, &mut || {}).expect("supply")));
            }
            let r = conv.record(k * 1163, raw, supply, Some(22.2), 0);
            totals.add(&r);
        }
        let per = t.elapsed().as_secs_f64() / scans as f64 * 1e6;
        let tx = faults.transactions.load(std::sync::atomic::Ordering::Relaxed) - tx0;
        println!(
            "CPU per 4-channel scan{} (driver + conversion + integration, bus wait excluded): {per:.2} µs ({:.2} I²C transactions per scan; {:.1} kJ integrated)",
            if with_supply { ", supply ADC every 64 scans" } else { "" },
            tx as f64 / scans as f64,
            totals.energy_kj
        );
    }
}
