//! The realtime clock's lateness statistics: every tick's publish time minus its due time, in
//! 1 µs buckets, written as `clock-report.json` when the clock stops.

/// Every realtime tick's lateness (publish time minus due time), in 1 µs buckets up to 50 ms.
pub struct Lateness {
    buckets: Vec<u64>,
    max_ns: u64,
    ticks: u64,
    skipped: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Lateness {
            buckets: vec![0; 50_001],
            max_ns: 0,
            ticks: 0,
            skipped: 0,
        }
    }
}

/// `clock-report.json`, written by a realtime clock when it stops.
#[derive(serde::Serialize)]
pub struct LatenessReport {
    /// Ticks sent.
    pub ticks: u64,
    /// Ticks skipped after overruns.
    pub skipped: u64,
    /// Median lateness, µs.
    pub lateness_us_p50: u64,
    /// 99th percentile, µs.
    pub lateness_us_p99: u64,
    /// The latest tick, µs.
    pub lateness_us_max: f64,
}

impl Lateness {
    /// One tick sent `late_ns` after it was due, after `skipped` missed ticks.
    pub fn add(&mut self, late_ns: u64, skipped: u64) {
        let us = (late_ns / 1000).min(self.buckets.len() as u64 - 1) as usize;
        self.buckets[us] += 1;
        self.max_ns = self.max_ns.max(late_ns);
        self.ticks += 1;
        self.skipped += skipped;
    }

    fn quantile(&self, q: f64) -> u64 {
        let target = (self.ticks as f64 * q).ceil() as u64;
        let mut seen = 0;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= target.max(1) {
                return us as u64;
            }
        }
        self.buckets.len() as u64 - 1
    }

    /// The figures of `clock-report.json`.
    pub fn report(&self) -> LatenessReport {
        LatenessReport {
            ticks: self.ticks,
            skipped: self.skipped,
            lateness_us_p50: self.quantile(0.5),
            lateness_us_p99: self.quantile(0.99),
            lateness_us_max: self.max_ns as f64 / 1e3,
        }
    }
}
