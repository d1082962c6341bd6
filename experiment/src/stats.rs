//! The statistics the experiments and the benches report, written once: mean and sample
//! standard deviation (Table I's), the median, percentiles, and a map over a thread pool whose
//! results do not depend on the scheduling.

use std::collections::VecDeque;
use std::sync::Mutex;

/// Mean and sample standard deviation, as Table I reports them.
///
/// ```
/// let (mean, std) = experiment::stats::mean_std(&[1.0, 2.0, 3.0]);
/// assert_eq!((mean, std), (2.0, 1.0));
/// ```
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let mean = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len().max(2) - 1) as f64;
    (mean, var.sqrt())
}

/// The median (the mean of the middle two of an even count); NaN when `xs` is empty.
///
/// ```
/// assert_eq!(experiment::stats::median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
/// ```
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// The `p`-th percentile (0–100) of `sorted` (ascending), by the nearest rank below; 0 when
/// empty.
///
/// ```
/// let xs: Vec<u64> = (1..=100).collect();
/// assert_eq!(experiment::stats::percentile(&xs, 50.0), 50);
/// assert_eq!(experiment::stats::percentile(&xs, 99.0), 99);
/// ```
pub fn percentile<T: Copy + Default>(sorted: &[T], p: f64) -> T {
    if sorted.is_empty() {
        return T::default();
    }
    let i = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[i.clamp(1, sorted.len()) - 1]
}

/// `f` over `items` on `jobs` threads; results in the order of `items`, whatever the scheduling.
///
/// ```
/// let squares = experiment::stats::parallel_map(2, vec![1, 2, 3], |x| x * x);
/// assert_eq!(squares, [1, 4, 9]);
/// ```
pub fn parallel_map<T: Send, R: Send>(
    jobs: usize,
    items: Vec<T>,
    f: impl Fn(T) -> R + Sync,
) -> Vec<R> {
    let queue = Mutex::new(items.into_iter().enumerate().collect::<VecDeque<_>>());
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| {
                // Take the next item and release the lock at once: a guard in a `while let`
                // condition would live through the body and serialise the workers.
                loop {
                    let next = queue.lock().expect("queue").pop_front();
                    let Some((i, item)) = next else { break };
                    let r = f(item);
                    results.lock().expect("results").push((i, r));
                }
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}
