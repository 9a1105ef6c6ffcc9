//! A simulated ADS1115 on a simulated I²C bus: the real register protocol
//! (pointer, config with OS/MUX/PGA/DR bits, conversion), conversions whose
//! value comes from a signal function of channel and time, and injectable
//! faults (NACKs, an absent device). Tests and the simulator drive the real
//! sensing code against it.

use crate::clock::Clock;
use embedded_hal::i2c::{ErrorKind, ErrorType, I2c, NoAcknowledgeSource, Operation};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

/// Volts at ADC input `channel` (0..=3) at time `t`.
pub type Signal = Arc<dyn Fn(usize, Duration) -> f64 + Send + Sync>;

/// Faults to inject, shared with the test that drives the bus.
#[derive(Default)]
pub struct SimFaults {
    /// The next this-many transactions are not acknowledged.
    pub nack_next: AtomicU32,
    /// The device is unplugged: nothing is acknowledged.
    pub absent: AtomicBool,
    /// Transactions seen.
    pub transactions: AtomicU64,
}

/// An I²C error of the simulated bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimI2cError(pub ErrorKind);

impl embedded_hal::i2c::Error for SimI2cError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

pub struct SimAds1115 {
    address: u8,
    pointer: u8,
    config: u16,
    conversion: u16,
    busy_polls: u32,
    polls_per_conversion: u32,
    signal: Signal,
    clock: Arc<dyn Clock>,
    faults: Arc<SimFaults>,
}

const OS: u16 = 0x8000;
const MODE_SINGLE: u16 = 0x0100;

impl SimAds1115 {
    /// A device at `address` whose conversions take `polls_per_conversion` status polls.
    pub fn new(
        address: u8,
        signal: Signal,
        clock: Arc<dyn Clock>,
        faults: Arc<SimFaults>,
        polls_per_conversion: u32,
    ) -> Self {
        SimAds1115 {
            address,
            pointer: 0,
            config: 0x8583, // power-on default
            conversion: 0,
            busy_polls: 0,
            polls_per_conversion,
            signal,
            clock,
            faults,
        }
    }

    fn fsr(&self) -> f64 {
        match (self.config >> 9) & 7 {
            0 => 6.144,
            1 => 4.096,
            2 => 2.048,
            3 => 1.024,
            4 => 0.512,
            _ => 0.256,
        }
    }

    fn write_register(&mut self, value: u16) {
        self.config = value & !OS;
        if value & OS != 0 && value & MODE_SINGLE != 0 {
            let mux = (value >> 12) & 7;
            // Single-ended inputs are MUX 4..=7; differential pairs read 0 here.
            let volts =
                if mux >= 4 { (self.signal)(usize::from(mux - 4), self.clock.now()) } else { 0.0 };
            let raw = (volts / self.fsr() * 32768.0).round().clamp(-32768.0, 32767.0) as i16;
            self.conversion = raw as u16;
            self.busy_polls = self.polls_per_conversion;
        }
    }

    fn read_register(&mut self) -> u16 {
        match self.pointer {
            0 => self.conversion,
            1 => {
                if self.busy_polls > 0 {
                    self.busy_polls -= 1;
                    self.config & !OS
                } else {
                    self.config | OS
                }
            }
            _ => 0,
        }
    }
}

impl ErrorType for SimAds1115 {
    type Error = SimI2cError;
}

impl I2c for SimAds1115 {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        self.faults.transactions.fetch_add(1, Ordering::Relaxed);
        let nack = SimI2cError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address));
        if address != self.address || self.faults.absent.load(Ordering::Relaxed) {
            return Err(nack);
        }
        if self
            .faults
            .nack_next
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1))
            .is_ok()
        {
            return Err(nack);
        }
        for op in operations {
            match op {
                Operation::Write(bytes) => {
                    if let Some(&p) = bytes.first() {
                        self.pointer = p;
                    }
                    if bytes.len() >= 3 && self.pointer == 1 {
                        self.write_register(u16::from_be_bytes([bytes[1], bytes[2]]));
                    }
                }
                Operation::Read(buf) => {
                    let v = self.read_register().to_be_bytes();
                    for (i, b) in buf.iter_mut().enumerate() {
                        *b = v.get(i).copied().unwrap_or(0);
                    }
                }
            }
        }
        Ok(())
    }
}

/// Several simulated ADS1115s on one simulated bus, each answering at its
/// own address (the current ADC and a supply ADC, say). Addresses nobody
/// answers are not acknowledged.
pub struct SimBus {
    devices: Vec<SimAds1115>,
}

impl SimBus {
    pub fn new(devices: Vec<SimAds1115>) -> Self {
        SimBus { devices }
    }
}

impl ErrorType for SimBus {
    type Error = SimI2cError;
}

impl I2c for SimBus {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        match self.devices.iter_mut().find(|d| d.address == address) {
            Some(d) => d.transaction(address, operations),
            None => Err(SimI2cError(ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address))),
        }
    }
}
