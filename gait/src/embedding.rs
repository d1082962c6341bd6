//! Phase embedding (Algorithm 1, Lines 6–7) and de-embedding (Line 17).
//!
//! Vectors are flat: sensor embedding y[m·C + c], motor embedding ū[n·C + c], gait u[n·C + c];
//! the same order as a model's weight rows and columns.

/// y_c ← y_c + g·Δt·a_c·(γ − y_c), for every modality (or motor) and segment.
pub fn embed(state: &mut [f64], signal: &[f64], activations: &[f64], gain_dt: f64) {
    let c = activations.len();
    debug_assert_eq!(state.len(), signal.len() * c);
    for (row, &s) in state.chunks_exact_mut(c).zip(signal) {
        for (x, &a) in row.iter_mut().zip(activations) {
            *x += gain_dt * a * (s - *x);
        }
    }
}

/// As [`embed`], but the rows whose bit is set in `absent` (no good reading this tick) are left
/// as they are: a stale or missing value never enters the embedding.
pub fn embed_present(
    state: &mut [f64],
    signal: &[f64],
    activations: &[f64],
    gain_dt: f64,
    absent: u64,
) {
    let c = activations.len();
    for (m, (row, &s)) in state.chunks_exact_mut(c).zip(signal).enumerate() {
        if absent & (1 << m) != 0 {
            continue;
        }
        for (x, &a) in row.iter_mut().zip(activations) {
            *x += gain_dt * a * (s - *x);
        }
    }
}

/// v[n] = clamp(Σ_c a_c u[n,c], −1, 1).
pub fn de_embed(gait: &[f64], activations: &[f64], out: &mut [f64]) {
    let c = activations.len();
    debug_assert_eq!(gait.len(), out.len() * c);
    for (v, row) in out.iter_mut().zip(gait.chunks_exact(c)) {
        let s: f64 = row.iter().zip(activations).map(|(u, a)| u * a).sum();
        *v = s.clamp(-1.0, 1.0);
    }
}
