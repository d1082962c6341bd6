//! Small presets for doc examples and tests (not part of the API).

use crate::preset::{Bootstrap, Hyper, Preset, Sizes, Variant};

/// N = 2, M = 6 (5 pose modalities + 1 effort), C = 4, P = 8 ticks: small enough to check
/// by hand.
pub fn small_preset() -> Preset {
    Preset {
        name: "small".into(),
        description: "test preset".into(),
        variant: Variant::Paper,
        clip_gait: false,
        control_modalities: Default::default(),
        ensemble_window: None,
        trust_radius: None,
        bayes: Default::default(),
        lifelong: Default::default(),
        sizes: Sizes { n: 2, m: 6 },
        hyper: Hyper {
            c: 4,
            t: 0.08,
            dt: 0.01,
            sigma_y: 0.1,
            sigma_u: 100.0,
            sigma_x: 100.0,
            kappa_x: 0.02,
            kappa_u: 0.01,
            s_ref_head: 0.03,
            s_ref_side: 0.03,
            s_ref_yaw: 0.03,
            s_ref_other: 1.0,
            y_bound_planar: 0.03,
            y_bound_turn: 0.12,
            embedding_gain: 1.0,
            goal_tolerance: 0.3,
        },
        bootstrap: Bootstrap {
            increments: 2,
            babble_periods: 3,
            track_periods: 2,
            babble_sigma: 0.2,
            ridge: 1e-3,
        },
    }
}

/// A global allocator that counts the allocations made on the current thread while counting is
/// on: the tests that prove a tick path allocates nothing install it with
/// `#[global_allocator] static GLOBAL: CountingAlloc = CountingAlloc;` and wrap the path in
/// [`counted`].
pub struct CountingAlloc;

thread_local! {
    static COUNTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static ALLOCATIONS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

fn count_one() {
    if COUNTING.with(std::cell::Cell::get) {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
    }
}

// SAFETY: every call is forwarded to the system allocator unchanged; counting only touches
// thread-local cells, which allocate nothing.
unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller's contract, passed on.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: the caller's contract, passed on.
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result with the allocations it made on this thread (with
/// [`CountingAlloc`] installed; 0 otherwise).
pub fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    let out = f();
    COUNTING.with(|c| c.set(false));
    (out, ALLOCATIONS.with(std::cell::Cell::get))
}
