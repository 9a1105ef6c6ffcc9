//! The ADS1115 through the `ads1x1x` driver: single-ended inputs A0–A3 read
//! one after another in single-shot mode (in continuous mode the first
//! result after a multiplexer switch still belongs to the previous channel).
//! Generic over any embedded-hal 1.0 I²C bus: rppal on the Pi, a mock or the
//! simulated ADC in tests. The optional supply ADC is one more of these.

use super::config::SenseConfig;
use ads1x1x::{Ads1x1x, DataRate16Bit, FullScaleRange, TargetAddr, channel, ic, mode};
use embedded_hal::i2c::{ErrorKind, I2c};

/// Why a reading failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdcError {
    /// The device did not acknowledge (absent, wrong address, bus noise).
    #[error("the ADS1115 did not answer (NACK) — is it wired and at the configured address?")]
    NoAcknowledge,
    #[error("I²C bus error: {0}")]
    Bus(String),
    #[error("the ADS1115 never finished a conversion ({0} polls)")]
    Timeout(u32),
}

fn classify<E: embedded_hal::i2c::Error>(e: ads1x1x::Error<E>) -> AdcError {
    match e {
        ads1x1x::Error::I2C(e) => match e.kind() {
            ErrorKind::NoAcknowledge(_) => AdcError::NoAcknowledge,
            other => AdcError::Bus(format!("{other:?}")),
        },
        ads1x1x::Error::InvalidInputData => AdcError::Bus("invalid input data".into()),
    }
}

type Device<I2C> = Ads1x1x<I2C, ic::Ads1115, ic::Resolution16Bit, mode::OneShot>;

/// Four current channels on one ADS1115.
pub struct CurrentAdc<I2C> {
    dev: Device<I2C>,
    /// Volts per count.
    lsb_v: f64,
    max_polls: u32,
}

fn target(address: u8) -> TargetAddr {
    match address {
        0x49 => TargetAddr::Vdd,
        0x4a => TargetAddr::Sda,
        0x4b => TargetAddr::Scl,
        _ => TargetAddr::Gnd,
    }
}

fn data_rate(sps: u32) -> DataRate16Bit {
    match sps {
        8 => DataRate16Bit::Sps8,
        16 => DataRate16Bit::Sps16,
        32 => DataRate16Bit::Sps32,
        64 => DataRate16Bit::Sps64,
        128 => DataRate16Bit::Sps128,
        250 => DataRate16Bit::Sps250,
        475 => DataRate16Bit::Sps475,
        _ => DataRate16Bit::Sps860,
    }
}

fn full_scale(v: f64) -> FullScaleRange {
    if v > 5.0 {
        FullScaleRange::Within6_144V
    } else if v > 3.0 {
        FullScaleRange::Within4_096V
    } else if v > 1.5 {
        FullScaleRange::Within2_048V
    } else if v > 0.75 {
        FullScaleRange::Within1_024V
    } else if v > 0.3 {
        FullScaleRange::Within0_512V
    } else {
        FullScaleRange::Within0_256V
    }
}

impl<I2C: I2c> CurrentAdc<I2C> {
    /// The current ADC of `cfg`: configures data rate and range. On
    /// failure the bus is handed back.
    pub fn new(i2c: I2C, cfg: &SenseConfig) -> Result<Self, (AdcError, I2C)> {
        Self::open(i2c, cfg.address, cfg.data_rate_sps, cfg.full_scale_v)
    }

    /// Any ADS1115 (the supply ADC too) at `address` with this data rate
    /// and full-scale range.
    pub fn open(
        i2c: I2C,
        address: u8,
        data_rate_sps: u32,
        full_scale_v: f64,
    ) -> Result<Self, (AdcError, I2C)> {
        let mut dev = Ads1x1x::new_ads1115(i2c, target(address));
        if let Err(e) = dev.set_data_rate(data_rate(data_rate_sps)) {
            return Err((classify(e), dev.destroy_ads1115()));
        }
        if let Err(e) = dev.set_full_scale_range(full_scale(full_scale_v)) {
            return Err((classify(e), dev.destroy_ads1115()));
        }
        // A conversion takes 1/rate; allow 20 of them before giving up.
        Ok(CurrentAdc { dev, lsb_v: full_scale_v / 32768.0, max_polls: 1000 })
    }

    /// Volts per ADC count.
    pub fn lsb_v(&self) -> f64 {
        self.lsb_v
    }

    /// One single-shot conversion of input `ch` (0..=3). `wait` runs between
    /// status polls (a sleep of about one conversion time on hardware).
    pub fn read(&mut self, ch: usize, wait: &mut dyn FnMut()) -> Result<i16, AdcError> {
        let mut polls = 0;
        loop {
            let r = match ch {
                0 => self.dev.read(channel::SingleA0),
                1 => self.dev.read(channel::SingleA1),
                2 => self.dev.read(channel::SingleA2),
                _ => self.dev.read(channel::SingleA3),
            };
            match r {
                Ok(v) => return Ok(v),
                Err(nb::Error::WouldBlock) => {
                    polls += 1;
                    if polls > self.max_polls {
                        return Err(AdcError::Timeout(polls));
                    }
                    wait();
                }
                Err(nb::Error::Other(e)) => return Err(classify(e)),
            }
        }
    }

    /// Reads A0–A3 in turn.
    pub fn scan(&mut self, wait: &mut dyn FnMut()) -> Result<[i16; 4], AdcError> {
        let mut out = [0i16; 4];
        for (ch, v) in out.iter_mut().enumerate() {
            *v = self.read(ch, wait)?;
        }
        Ok(out)
    }

    /// Gives the bus back.
    pub fn release(self) -> I2C {
        self.dev.destroy_ads1115()
    }
}
