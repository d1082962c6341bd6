//! Same seed, same preset, same inputs: bit-identical outputs; and a checkpoint continues
//! exactly where it stopped.

use gait::regression::{Dataset, fit};
use gait::testing::small_preset;
use gait::{Ablation, Controller, Start};

fn gamma(k: u64) -> Vec<f64> {
    (0..6)
        .map(|m| 0.02 * ((k as f64) * 0.21 + m as f64 * 0.7).sin() + 0.001 * (k % 7) as f64)
        .collect()
}

fn y_ref(k: u64) -> Vec<f64> {
    let mut r = vec![0.0; 6];
    r[gait::sensors::HEAD] = 0.03;
    r[gait::sensors::YAW] = 0.05 * ((k / 40) as f64).cos();
    r
}

/// Runs a whole bootstrap (babble, fit, track, twice, then deploy) from tick `from` to `to`,
/// returning the bits of every command. The learner is the real regression.
fn run(ctl: &mut Controller, data: &mut Dataset, from: u64, to: u64) -> Vec<u64> {
    let mut bits = Vec::new();
    for k in from..to {
        let obs = ctl.observe(k, &gamma(k)).unwrap();
        if obs.sample {
            let (u, y) = ctl.last_sample();
            data.push(u, y);
        }
        if obs.babble_complete {
            let model = fit(ctl.sizes(), ctl.base_gait(), data, 1e-3).unwrap();
            *data = Dataset::new(8, 24);
            ctl.offer_model(model).unwrap();
        }
        bits.extend(ctl.act(&y_ref(k)).unwrap().iter().map(|v| v.to_bits()));
    }
    bits
}

fn fresh(seed: u64) -> Controller {
    let mut preset = small_preset();
    preset.bootstrap.babble_periods = 12; // more samples than the 8 gait inputs
    Controller::new(&preset, Ablation::default(), seed, Start::Bootstrap)
}

#[test]
fn same_seed_same_bits_other_seed_other_bits() {
    let a = run(&mut fresh(42), &mut Dataset::new(8, 24), 0, 600);
    let b = run(&mut fresh(42), &mut Dataset::new(8, 24), 0, 600);
    let c = run(&mut fresh(43), &mut Dataset::new(8, 24), 0, 600);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

/// The commands of a fixed run, hashed: pins the arithmetic, so that a build with other CPU
/// features (.cargo/config.toml) or another compiler that changed a single bit is caught.
/// If you change the algorithm on purpose, update the constant and say why in the commit.
#[test]
fn golden_command_hash() {
    let bits = run(&mut fresh(42), &mut Dataset::new(8, 24), 0, 600);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325; // FNV-1a over the command bits
    for b in bits {
        for byte in b.to_le_bytes() {
            h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    assert_eq!(h, GOLDEN, "command hash changed: {h:#018x}");
}

const GOLDEN: u64 = 0x8186_c10a_478a_e769;

#[test]
fn checkpoint_continues_bit_identically() {
    // Uninterrupted.
    let whole = run(&mut fresh(7), &mut Dataset::new(8, 24), 0, 700);
    // Interrupted at several points (mid-babble, mid-track, in deploy): state through JSON,
    // a new controller, then on.
    for cut in [50u64, 130, 250, 333, 650] {
        let mut ctl = fresh(7);
        let mut data = Dataset::new(8, 24);
        let mut bits = run(&mut ctl, &mut data, 0, cut);
        let json = serde_json::to_string(&ctl.state()).unwrap();
        let state = serde_json::from_str(&json).unwrap();
        let mut restored = Controller::restore(
            ctl.preset(),
            ctl.ablation(),
            ctl.seed(),
            ctl.models().to_vec(),
            state,
        )
        .unwrap();
        bits.extend(run(&mut restored, &mut data, cut, 700));
        let first_diff = bits.iter().zip(&whole).position(|(a, b)| a != b);
        assert_eq!(
            first_diff, None,
            "restored at tick {cut}: commands differ from value index {first_diff:?}"
        );
        assert_eq!(bits.len(), whole.len());
    }
}
