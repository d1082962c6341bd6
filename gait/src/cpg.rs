//! The CPG-RBF network (Algorithm 1, Lines 3–5): a discrete phase counter and C radial basis
//! activations around the segment centres μ_c = 2π(c + 0.5)/C.

use std::f64::consts::TAU;

/// Where the CPG is at one tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Phase {
    /// Tick index k (from the clock).
    pub k: u64,
    /// p_k = (k + 1) mod P: the counter is incremented before use, as Line 3.
    pub p: u32,
    /// c* = floor(C·p/P), the segment that holds φ.
    pub segment: usize,
    /// Index of the period the tick belongs to: (k + 1) div P. It changes exactly where p = 0.
    pub period: u64,
}

/// The phase clock of one controller: P ticks per period, C segments.
#[derive(Clone, Debug, PartialEq)]
pub struct Cpg {
    period_ticks: u32,
    segments: usize,
}

impl Cpg {
    /// A CPG of `period_ticks` ticks per period and `segments` phase segments (P ≥ C ≥ 1).
    pub fn new(period_ticks: u32, segments: usize) -> Self {
        assert!(
            segments >= 1 && period_ticks as usize >= segments,
            "P >= C >= 1"
        );
        Cpg {
            period_ticks,
            segments,
        }
    }

    /// Ticks per gait period (P).
    pub fn period_ticks(&self) -> u32 {
        self.period_ticks
    }

    /// Phase segments (C).
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// The phase at tick k.
    pub fn phase(&self, k: u64) -> Phase {
        let big_p = u64::from(self.period_ticks);
        let p = ((k + 1) % big_p) as u32;
        // Integer arithmetic, so the segment boundaries are exact.
        let segment = (self.segments as u64 * u64::from(p) / big_p) as usize;
        Phase {
            k,
            p,
            segment,
            period: (k + 1) / big_p,
        }
    }

    /// φ = 2π p / P.
    pub fn angle(&self, phase: &Phase) -> f64 {
        TAU * f64::from(phase.p) / f64::from(self.period_ticks)
    }

    /// a_c = softmax_c(−|e^{jφ} − e^{jμ_c}|²), with |e^{jφ} − e^{jμ}|² = 2 − 2cos(φ − μ).
    pub fn activations(&self, phase: &Phase, out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.segments);
        let phi = self.angle(phase);
        let c_f = self.segments as f64;
        let mut sum = 0.0;
        for (c, a) in out.iter_mut().enumerate() {
            let mu = TAU * (c as f64 + 0.5) / c_f;
            let dist2 = 2.0 - 2.0 * (phi - mu).cos();
            *a = (-dist2).exp();
            sum += *a;
        }
        for a in out.iter_mut() {
            *a /= sum;
        }
    }
}
