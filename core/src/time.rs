//! Timestamps and clocks. Every frame, result and command carries a [`Timestamp`]; loops read
//! time from a [`Clock`] so that tests and replay can drive time by hand.

use serde::{Deserialize, Serialize};

/// A point in time in nanoseconds since an arbitrary epoch (the session start, a recording's
/// first message, or the Unix epoch for live devices).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Timestamp {
    ns: u64,
}

impl Timestamp {
    /// The epoch itself.
    pub const ZERO: Self = Self { ns: 0 };

    /// From nanoseconds.
    pub const fn from_ns(ns: u64) -> Self {
        Self { ns }
    }

    /// From seconds; negative and non-finite inputs clamp to zero.
    pub fn from_secs(secs: f64) -> Self {
        if secs.is_finite() && secs > 0.0 {
            Self { ns: (secs * 1e9).round() as u64 }
        } else {
            Self::ZERO
        }
    }

    /// Nanoseconds since the epoch.
    pub const fn as_ns(self) -> u64 {
        self.ns
    }

    /// Seconds since the epoch.
    pub fn as_secs(self) -> f64 {
        self.ns as f64 * 1e-9
    }

    /// `self - earlier` in seconds; negative when `earlier` is later.
    pub fn secs_since(self, earlier: Self) -> f64 {
        (self.ns as f64 - earlier.ns as f64) * 1e-9
    }

    /// This time plus `secs` seconds (saturating at the epoch).
    pub fn plus_secs(self, secs: f64) -> Self {
        Self::from_secs(self.as_secs() + secs)
    }

    /// This time plus `ns` nanoseconds (saturating).
    pub const fn plus_ns(self, ns: u64) -> Self {
        Self { ns: self.ns.saturating_add(ns) }
    }
}

/// A source of time. Live loops use a monotonic clock; tests and replay use [`ManualClock`].
pub trait Clock: Send + Sync {
    /// The current time.
    fn now(&self) -> Timestamp;
}

/// A clock that only moves when told to. Shareable between threads.
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: std::sync::atomic::AtomicU64,
}

impl ManualClock {
    /// A clock standing at `start`.
    pub fn new(start: Timestamp) -> Self {
        Self { now_ns: std::sync::atomic::AtomicU64::new(start.as_ns()) }
    }

    /// Sets the time.
    pub fn set(&self, t: Timestamp) {
        self.now_ns.store(t.as_ns(), std::sync::atomic::Ordering::SeqCst);
    }

    /// Moves the time forward by `ns`.
    pub fn advance_ns(&self, ns: u64) {
        self.now_ns.fetch_add(ns, std::sync::atomic::Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Timestamp {
        Timestamp::from_ns(self.now_ns.load(std::sync::atomic::Ordering::SeqCst))
    }
}

/// The monotonic wall clock, counting from its creation.
#[derive(Debug)]
pub struct MonotonicClock {
    start: std::time::Instant,
}

impl MonotonicClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self { start: std::time::Instant::now() }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Timestamp {
        Timestamp::from_ns(self.start.elapsed().as_nanos() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_round_trip_and_clamp() {
        assert_eq!(Timestamp::from_secs(1.5).as_ns(), 1_500_000_000);
        assert_eq!(Timestamp::from_secs(-3.0), Timestamp::ZERO);
        assert_eq!(Timestamp::from_secs(f64::NAN), Timestamp::ZERO);
        let a = Timestamp::from_ns(2_000_000_000);
        assert!((a.secs_since(Timestamp::from_ns(500_000_000)) - 1.5).abs() < 1e-12);
        assert!(Timestamp::ZERO.secs_since(a) < 0.0);
    }

    #[test]
    fn manual_clock_moves_only_when_told() {
        let clock = ManualClock::new(Timestamp::from_ns(10));
        assert_eq!(clock.now().as_ns(), 10);
        clock.advance_ns(5);
        assert_eq!(clock.now().as_ns(), 15);
        clock.set(Timestamp::from_ns(3));
        assert_eq!(clock.now().as_ns(), 3);
    }
}
