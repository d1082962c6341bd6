//! The supervisor's restart policy, as a rule over one process's deaths: at once, then with a
//! pause once it has died [`RestartPolicy::burst`] times within [`RestartPolicy::burst_window`];
//! it gives up (and the stack stops) only after [`RestartPolicy::give_up_after`] restarts
//! within [`RestartPolicy::give_up_window`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// When to restart a process that died, and when to give up on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RestartPolicy {
    /// Deaths within `burst_window` beyond which each restart waits `pause`.
    pub burst: usize,
    /// See `burst`.
    pub burst_window: Duration,
    /// The wait of a restart in a burst.
    pub pause: Duration,
    /// Deaths within `give_up_window` beyond which the supervisor gives up.
    pub give_up_after: usize,
    /// See `give_up_after`.
    pub give_up_window: Duration,
}

impl Default for RestartPolicy {
    /// At once; 0.5 s apart after 5 deaths within 10 s; give up after 30 within a minute.
    fn default() -> Self {
        RestartPolicy {
            burst: 5,
            burst_window: Duration::from_secs(10),
            pause: Duration::from_millis(500),
            give_up_after: 30,
            give_up_window: Duration::from_secs(60),
        }
    }
}

/// What to do about a process that just died.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Start it again after this long.
    RestartAfter(Duration),
    /// Stop the stack: it died this many times within the give-up window.
    GiveUp(usize),
}

/// One process's recent deaths, as the policy counts them.
#[derive(Clone, Debug, Default)]
pub struct Deaths(VecDeque<Instant>);

impl RestartPolicy {
    /// The process died at `now`; `deaths` holds its earlier ones (and keeps this one).
    ///
    /// ```
    /// use services::control::restart::{Deaths, RestartPolicy, Verdict};
    /// use std::time::{Duration, Instant};
    /// let policy = RestartPolicy::default();
    /// let mut deaths = Deaths::default();
    /// assert_eq!(policy.on_death(&mut deaths, Instant::now()), Verdict::RestartAfter(Duration::ZERO));
    /// ```
    pub fn on_death(&self, deaths: &mut Deaths, now: Instant) -> Verdict {
        let d = &mut deaths.0;
        d.push_back(now);
        while d
            .front()
            .is_some_and(|t| now.duration_since(*t) > self.give_up_window)
        {
            d.pop_front();
        }
        if d.len() > self.give_up_after {
            return Verdict::GiveUp(d.len());
        }
        let recent = d
            .iter()
            .filter(|t| now.duration_since(**t) < self.burst_window)
            .count();
        Verdict::RestartAfter(if recent > self.burst {
            self.pause
        } else {
            Duration::ZERO
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deaths_every(policy: &RestartPolicy, n: usize, gap: Duration) -> Vec<Verdict> {
        let t0 = Instant::now();
        let mut deaths = Deaths::default();
        (0..n)
            .map(|i| policy.on_death(&mut deaths, t0 + gap * i as u32))
            .collect()
    }

    #[test]
    fn a_process_that_dies_now_and_then_is_restarted_at_once() {
        let p = RestartPolicy::default();
        let v = deaths_every(&p, 100, Duration::from_secs(3));
        assert!(
            v.iter()
                .all(|v| *v == Verdict::RestartAfter(Duration::ZERO))
        );
    }

    #[test]
    fn the_sixth_death_within_ten_seconds_waits_half_a_second() {
        let p = RestartPolicy::default();
        let v = deaths_every(&p, 7, Duration::from_secs(1));
        assert!(
            v[..5]
                .iter()
                .all(|v| *v == Verdict::RestartAfter(Duration::ZERO))
        );
        assert_eq!(v[5], Verdict::RestartAfter(Duration::from_millis(500)));
        assert_eq!(v[6], Verdict::RestartAfter(Duration::from_millis(500)));
    }

    #[test]
    fn it_gives_up_after_thirty_restarts_within_a_minute_and_not_before() {
        let p = RestartPolicy::default();
        let v = deaths_every(&p, 31, Duration::from_millis(100));
        assert!(
            v[..30]
                .iter()
                .all(|v| matches!(v, Verdict::RestartAfter(_)))
        );
        assert_eq!(v[30], Verdict::GiveUp(31));
    }

    #[test]
    fn deaths_older_than_a_minute_are_forgotten() {
        let p = RestartPolicy::default();
        // 31 deaths, 2.5 s apart: never more than 25 within a minute.
        let v = deaths_every(&p, 31, Duration::from_millis(2500));
        assert!(v.iter().all(|v| matches!(v, Verdict::RestartAfter(_))));
    }
}
