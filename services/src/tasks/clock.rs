//! The CPG clock: publishes tick k every Δt. Lockstep: k advances by one per call.

use ipc_schema::frames::Tick;

#[derive(Clone, Debug)]
pub struct Clock {
    next: u64,
    period_ticks: u32,
}

impl Clock {
    /// Starting at tick `first` (0 for a fresh run; a checkpoint's next tick to continue).
    pub fn new(first: u64, period_ticks: u32) -> Self {
        Clock {
            next: first,
            period_ticks,
        }
    }

    pub fn tick(&mut self) -> Tick {
        let k = self.next;
        self.next += 1;
        Tick {
            k,
            t_ns: k * 10_000_000,
            p: ((k + 1) % u64::from(self.period_ticks)) as u32,
            skipped: 0,
        }
    }
}
