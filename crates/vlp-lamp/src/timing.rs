//! From a tone and a timer to the exact LED edges: which prescaler, period
//! and compare values a PWM timer needs, what frequency and duty they really
//! give (the error a finite timer resolution makes), and the periodic
//! schedule of on/off edges in timer ticks.

/// The hardware timer that drives the LED: a counter clocked at
/// `clock_hz / prescaler` that wraps after `period` ticks (at most
/// `2^counter_bits`), with a compare value that switches the LED off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timer {
    /// The timer's input clock, Hz.
    pub clock_hz: u32,
    /// Width of the counter, bits (2 to 32).
    pub counter_bits: u8,
    /// The largest prescaler (clock divider) the timer offers (1 = none).
    pub max_prescaler: u32,
}

impl Timer {
    /// A 16 MHz, 16-bit timer with dividers up to 128: the PWM block of a
    /// common Bluetooth LE system-on-chip (nRF52-class), the seed's lamp
    /// controller.
    pub const BLE_SOC: Timer = Timer {
        clock_hz: 16_000_000,
        counter_bits: 16,
        max_prescaler: 128,
    };

    fn check(&self) -> Result<(), TimingError> {
        if self.clock_hz == 0 || !(2..=32).contains(&self.counter_bits) || self.max_prescaler == 0 {
            return Err(TimingError::BadTimer);
        }
        Ok(())
    }

    fn max_period(&self) -> u64 {
        1u64 << self.counter_bits
    }
}

/// A tone as the lamp stores it: integers, so that a chip without a
/// floating-point unit handles it exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Tone {
    /// Frequency, millihertz.
    pub frequency_mhz: u32,
    /// Duty cycle, basis points (1/10000 of the period on).
    pub duty_bp: u16,
}

impl Tone {
    /// The lowest frequency a lamp accepts (the contract's 500 Hz).
    pub const MIN_FREQUENCY_MHZ: u32 = 500_000;
    /// The highest frequency a lamp accepts, 100 kHz (a camera's stripes
    /// need four rows a period, so this is beyond every camera's limit).
    pub const MAX_FREQUENCY_MHZ: u32 = 100_000_000;
    /// The duty cycles the contract allows, basis points.
    pub const DUTY_BP: core::ops::RangeInclusive<u16> = 1500..=8500;

    /// Frequency in hertz.
    pub fn frequency_hz(&self) -> f64 {
        f64::from(self.frequency_mhz) / 1000.0
    }

    /// Duty as a fraction.
    pub fn duty(&self) -> f64 {
        f64::from(self.duty_bp) / 10_000.0
    }

    /// Whether the values are within the ranges a lamp accepts; the name
    /// of the first field that is not.
    pub fn check(&self) -> Result<(), &'static str> {
        if !(Self::MIN_FREQUENCY_MHZ..=Self::MAX_FREQUENCY_MHZ).contains(&self.frequency_mhz) {
            return Err("frequency");
        }
        if !Self::DUTY_BP.contains(&self.duty_bp) {
            return Err("duty");
        }
        Ok(())
    }
}

/// Why a tone cannot be made by a timer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimingError {
    /// The timer description itself is impossible (no clock, a counter of
    /// fewer than 2 or more than 32 bits, no prescaler).
    BadTimer,
    /// The tone is out of the lamp's ranges (the field named).
    OutOfRange(&'static str),
    /// The frequency needs a larger prescaler than the timer has.
    TooSlow,
    /// The period would be shorter than 4 ticks: the duty could not be set.
    TooFast,
}

impl core::fmt::Display for TimingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TimingError::BadTimer => write!(
                f,
                "impossible timer (clock 0, counter not 2..=32 bits, or no prescaler)"
            ),
            TimingError::OutOfRange(field) => write!(f, "`{field}` is out of the lamp's range"),
            TimingError::TooSlow => write!(f, "the frequency is too low for this timer's largest prescaler"),
            TimingError::TooFast => write!(f, "the frequency is too high for this timer (period under 4 ticks)"),
        }
    }
}

/// The smallest prescaler whose period of `frequency_mhz` (millihertz)
/// fits the counter, and that period in ticks (at least 4).
pub(crate) fn period_for(timer: &Timer, frequency_mhz: u64) -> Result<(u32, u32), TimingError> {
    timer.check()?;
    if frequency_mhz == 0 {
        return Err(TimingError::TooSlow);
    }
    // Ticks per period at prescaler 1: clock * 1000 / f_mHz.
    let numer = u64::from(timer.clock_hz) * 1000;
    let f = frequency_mhz;
    let max = timer.max_period();
    let mut prescaler = numer.div_ceil(f * max).max(1);
    let mut period = div_round(numer, prescaler * f);
    if period > max {
        prescaler += 1;
        period = div_round(numer, prescaler * f);
    }
    if prescaler > u64::from(timer.max_prescaler) {
        return Err(TimingError::TooSlow);
    }
    if period < 4 {
        return Err(TimingError::TooFast);
    }
    // Both fit: period <= 2^32 and prescaler <= max_prescaler (a u32).
    Ok((prescaler as u32, period.min(u64::from(u32::MAX)) as u32))
}

/// The register values that make a tone, as a PWM timer takes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PwmRegisters {
    /// Clock divider (1 = the timer's clock).
    pub prescaler: u32,
    /// The counter's top value: it counts 0..=top, a period of top + 1 ticks.
    pub top: u32,
    /// The LED is on while the counter is below this value.
    pub compare: u32,
}

/// A tone realised on a timer: the registers and the error they make.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneTiming {
    /// The tone asked for.
    pub tone: Tone,
    /// The timer's clock, Hz.
    pub clock_hz: u32,
    /// The clock divider chosen (the smallest that fits the period in the
    /// counter: the finest resolution).
    pub prescaler: u32,
    /// Ticks per period.
    pub period_ticks: u32,
    /// Ticks on per period (from tick 0).
    pub on_ticks: u32,
}

fn div_round(n: u64, d: u64) -> u64 {
    (n + d / 2) / d
}

impl ToneTiming {
    /// The registers for `tone` on `timer`.
    pub fn new(timer: &Timer, tone: Tone) -> Result<Self, TimingError> {
        timer.check()?;
        tone.check().map_err(TimingError::OutOfRange)?;
        let (prescaler, period_ticks) = period_for(timer, u64::from(tone.frequency_mhz))?;
        let period = u64::from(period_ticks);
        // Below the period, so it fits as the period does.
        let on = div_round(u64::from(tone.duty_bp) * period, 10_000).clamp(1, period - 1);
        Ok(Self {
            tone,
            clock_hz: timer.clock_hz,
            prescaler,
            period_ticks,
            on_ticks: on as u32,
        })
    }

    /// The frequency the registers really give, Hz.
    pub fn frequency_hz(&self) -> f64 {
        f64::from(self.clock_hz) / (f64::from(self.prescaler) * f64::from(self.period_ticks))
    }

    /// The duty the registers really give.
    pub fn duty(&self) -> f64 {
        f64::from(self.on_ticks) / f64::from(self.period_ticks)
    }

    /// Achieved minus asked frequency, Hz.
    pub fn frequency_error_hz(&self) -> f64 {
        self.frequency_hz() - self.tone.frequency_hz()
    }

    /// Achieved minus asked duty.
    pub fn duty_error(&self) -> f64 {
        self.duty() - self.tone.duty()
    }

    /// The values to write into the timer.
    pub fn registers(&self) -> PwmRegisters {
        PwmRegisters {
            prescaler: self.prescaler,
            top: self.period_ticks - 1,
            compare: self.on_ticks,
        }
    }

    /// The periodic edge schedule: on at tick 0, off at the compare value.
    pub fn schedule(&self) -> Schedule {
        let mut s = Schedule::empty(self.clock_hz, self.prescaler, self.period_ticks);
        s.push(Edge { at_tick: 0, on: true });
        s.push(Edge {
            at_tick: self.on_ticks,
            on: false,
        });
        s
    }
}

/// The most edges one period of a [`Schedule`] holds.
pub const MAX_EDGES: usize = 256;

/// One switch of the LED.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// Ticks from the start of the period.
    pub at_tick: u32,
    /// The level from this tick on.
    pub on: bool,
}

/// The LED's on/off edges over one period, repeated forever; before the
/// first edge of a period the level is that of the period's last edge.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    clock_hz: u32,
    prescaler: u32,
    period_ticks: u32,
    edges: [Edge; MAX_EDGES],
    len: usize,
}

impl Schedule {
    pub(crate) fn empty(clock_hz: u32, prescaler: u32, period_ticks: u32) -> Self {
        Self {
            clock_hz,
            prescaler,
            period_ticks,
            edges: [Edge { at_tick: 0, on: false }; MAX_EDGES],
            len: 0,
        }
    }

    /// Appends an edge (callers keep them in tick order, within the period).
    pub(crate) fn push(&mut self, e: Edge) -> bool {
        let Some(slot) = self.edges.get_mut(self.len) else {
            return false;
        };
        *slot = e;
        self.len += 1;
        true
    }

    /// The edges of one period, in tick order.
    pub fn edges(&self) -> &[Edge] {
        &self.edges[..self.len]
    }

    /// Ticks per period.
    pub fn period_ticks(&self) -> u32 {
        self.period_ticks
    }

    /// Seconds per tick.
    pub fn tick_s(&self) -> f64 {
        f64::from(self.prescaler) / f64::from(self.clock_hz)
    }

    /// Seconds per period.
    pub fn period_s(&self) -> f64 {
        self.tick_s() * f64::from(self.period_ticks)
    }

    /// The level at `tick` ticks after the start of some period.
    pub fn level_at(&self, tick: u64) -> bool {
        let t = (tick % u64::from(self.period_ticks)) as u32;
        let edges = self.edges();
        match edges.iter().rposition(|e| e.at_tick <= t) {
            Some(i) => edges[i].on,
            None => edges.last().is_some_and(|e| e.on),
        }
    }

    /// The stretches of one period during which the LED is on, as
    /// `(start, end)` ticks (`end` may be the period's length).
    pub fn on_intervals(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let edges = self.edges();
        let wrap_on = edges.last().is_some_and(|e| e.on);
        let first_at = edges.first().map_or(self.period_ticks, |e| e.at_tick);
        // On from tick 0 up to the first edge when the last edge left it on.
        let head = (wrap_on && first_at > 0).then_some((0, first_at));
        let body = edges.iter().enumerate().filter(|(_, e)| e.on).map(move |(i, e)| {
            let end = edges.get(i + 1).map_or(self.period_ticks, |n| n.at_tick);
            (e.at_tick, end)
        });
        head.into_iter().chain(body).filter(|(a, b)| b > a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_that_divides_the_clock_is_exact() {
        let t = ToneTiming::new(
            &Timer::BLE_SOC,
            Tone {
                frequency_mhz: 2_000_000,
                duty_bp: 5000,
            },
        )
        .unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!(
            t.registers(),
            PwmRegisters {
                prescaler: 1,
                top: 7999,
                compare: 4000
            }
        );
        assert_eq!(t.frequency_error_hz(), 0.0);
        assert_eq!(t.duty_error(), 0.0);
    }

    #[test]
    fn the_error_is_that_of_the_resolution() {
        // 1 MHz, 8-bit: 3 kHz needs 333.3 ticks, so a prescaler of 2 and
        // 167 ticks: 2994.0 Hz, an error of -6 Hz; duty 0.3 -> 50/167.
        let timer = Timer {
            clock_hz: 1_000_000,
            counter_bits: 8,
            max_prescaler: 8,
        };
        let t = ToneTiming::new(
            &timer,
            Tone {
                frequency_mhz: 3_000_000,
                duty_bp: 3000,
            },
        )
        .unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!((t.prescaler, t.period_ticks, t.on_ticks), (2, 167, 50));
        assert!((t.frequency_error_hz() - (1e6 / 334.0 - 3000.0)).abs() < 1e-9);
        assert!(t.frequency_error_hz().abs() < 3000.0 / 167.0);
        assert!(t.duty_error().abs() <= 0.5 / 167.0 + 1e-12);
    }

    #[test]
    fn impossible_tones_say_why() {
        let small = Timer {
            clock_hz: 1_000_000,
            counter_bits: 8,
            max_prescaler: 1,
        };
        let tone = |f| Tone {
            frequency_mhz: f,
            duty_bp: 5000,
        };
        assert_eq!(ToneTiming::new(&small, tone(600_000)), Err(TimingError::TooSlow));
        assert_eq!(
            ToneTiming::new(&small, tone(100_000_000)).map(|t| t.period_ticks),
            Ok(10)
        );
        let slow_clock = Timer {
            clock_hz: 200_000,
            ..small
        };
        assert_eq!(
            ToneTiming::new(&slow_clock, tone(90_000_000)),
            Err(TimingError::TooFast)
        );
        assert_eq!(
            ToneTiming::new(&small, tone(400_000)),
            Err(TimingError::OutOfRange("frequency"))
        );
        let bad = Timer {
            counter_bits: 40,
            ..small
        };
        assert_eq!(ToneTiming::new(&bad, tone(1_000_000)), Err(TimingError::BadTimer));
    }

    #[test]
    fn the_schedule_is_on_then_off() {
        let t = ToneTiming::new(
            &Timer::BLE_SOC,
            Tone {
                frequency_mhz: 3_333_000,
                duty_bp: 2500,
            },
        )
        .unwrap_or_else(|e| unreachable!("{e}"));
        let s = t.schedule();
        assert!(s.level_at(0));
        assert!(s.level_at(u64::from(t.on_ticks) - 1));
        assert!(!s.level_at(u64::from(t.on_ticks)));
        assert!(s.level_at(u64::from(t.period_ticks)));
        let on: Vec<_> = s.on_intervals().collect();
        assert_eq!(on, [(0, t.on_ticks)]);
        assert!((s.period_s() - 1.0 / t.frequency_hz()).abs() < 1e-15);
    }
}
