//! Presets, world models and checkpoints on disk: what is written reads back exactly, and a
//! damaged or mismatched file is refused with its name and what was wrong.

use gait::testing::small_preset;
use gait::world_model::{Provenance, WorldModel};
use gait::{Ablation, Controller, ForwardModel, Start};
use nalgebra::DMatrix;
use services::files::{self, ReadError};
use services::testing::TempDir;
use std::path::Path;

fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("aicgait-files-{name}"))
}

fn model(salt: f64) -> ForwardModel {
    let w = DMatrix::from_fn(24, 8, |i, j| ((i * 8 + j) as f64 * 0.37 + salt).sin() / 3.0);
    let base = (0..8).map(|j| 0.01 * j as f64 - salt).collect();
    let bias = (0..24).map(|i| (i as f64 + salt).cos() * 1e-3).collect();
    ForwardModel::new((2, 6, 4), base, bias, w).unwrap()
}

fn world_model() -> WorldModel {
    let prov = Provenance {
        preset: Some("small".into()),
        seed: Some(3),
        samples_per_model: vec![300, 300],
        ..Default::default()
    };
    WorldModel::from_models((2, 6, 4), &[model(0.1), model(0.2)], Some(prov))
}

fn only_file(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn shipped_presets_are_the_papers_hyperparameters() {
    // H = (C, σ_y, σ_u, σ_x, κ_x, κ_u, s_head, s_side, s_yaw, s_other, b_planar, b_turn), as the paper writes it.
    let h = |name: &str| {
        let p = services::presets::load(name).unwrap();
        let h = p.hyper.clone();
        assert_eq!(
            (p.variant, p.clip_gait, h.embedding_gain, p.period_ticks()),
            (gait::preset::Variant::Paper, false, 1.0, 125)
        );
        (
            h.c,
            h.sigma_y,
            h.sigma_u,
            h.sigma_x,
            h.kappa_x,
            h.kappa_u,
            h.s_ref_head,
            h.s_ref_side,
            h.s_ref_yaw,
            h.s_ref_other,
            h.y_bound_planar,
            h.y_bound_turn,
        )
    };
    assert_eq!(
        h("phantomx-sim"),
        (
            4, 0.1, 100.0, 100.0, 0.02, 0.01, 0.03, 0.03, 0.03, 1.0, 0.03, 0.12
        )
    );
    assert_eq!(
        h("daisy"),
        (
            6, 0.1, 100.0, 100.0, 0.02, 0.02, 0.03, 0.03, 0.02, 1.0, 0.02, 0.03
        )
    );
    let p = services::presets::load("phantomx-sim").unwrap();
    assert_eq!(
        (
            p.bootstrap.increments,
            p.bootstrap.babble_periods,
            p.bootstrap.track_periods
        ),
        (3, 300, 115)
    );
    let unknown = services::presets::load("phantomx").unwrap_err().to_string();
    assert!(
        unknown.contains("unknown preset `phantomx`")
            && unknown.contains("phantomx-sim-meanref-clip")
            && unknown.contains("daisy"),
        "{unknown}"
    );
}

#[test]
fn world_model_round_trips_exactly_and_atomically() {
    let dir = temp_dir("roundtrip");
    let path = dir.join("wm.json");
    let wm = world_model();
    files::write_world_model(&path, &wm).unwrap();
    assert_eq!(only_file(&dir), ["wm.json"], "no temporary file left");
    let (read, models) = files::read_world_model(&path).unwrap();
    assert_eq!(
        models,
        vec![model(0.1), model(0.2)],
        "every number bit for bit"
    );
    assert!(read.checksum.as_deref().unwrap().starts_with("crc32:"));
    assert_eq!(read.provenance, wm.provenance);
    // Overwriting replaces the file whole.
    let one = WorldModel::from_models((2, 6, 4), &[model(0.5)], None);
    files::write_world_model(&path, &one).unwrap();
    assert_eq!(files::read_world_model(&path).unwrap().1, vec![model(0.5)]);
}

#[test]
fn a_reader_ignores_unknown_fields_and_accepts_no_checksum() {
    let dir = temp_dir("unknown");
    let path = dir.join("wm.json");
    files::write_world_model(&path, &world_model()).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["comment"] = "from a newer writer".into();
    v["models"][0]["fitted_at"] = 12345.into();
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    assert_eq!(files::read_world_model(&path).unwrap().1.len(), 2);
    v.as_object_mut().unwrap().remove("checksum");
    v.as_object_mut().unwrap().remove("provenance");
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    assert_eq!(files::read_world_model(&path).unwrap().1.len(), 2);
}

#[test]
fn damaged_world_models_are_refused_by_name() {
    let dir = temp_dir("damaged");
    let path = dir.join("wm.json");
    files::write_world_model(&path, &world_model()).unwrap();
    let good = std::fs::read(&path).unwrap();
    // One flipped byte in a number: caught by the checksum.
    let digit = good
        .iter()
        .rposition(|b| b.is_ascii_digit() && *b != b'0' && *b != b'9')
        .unwrap()
        - 40;
    let digit = digit
        + good[digit..]
            .iter()
            .position(|b| (b'1'..=b'8').contains(b))
            .unwrap();
    let mut bad = good.clone();
    bad[digit] += 1;
    std::fs::write(&path, &bad).unwrap();
    let err = files::read_world_model(&path).unwrap_err();
    assert!(matches!(err, ReadError::Checksum { .. }), "{err}");
    assert!(err.to_string().contains("wm.json"));
    // A flipped structural byte: not JSON any more.
    let mut bad = good.clone();
    bad[0] = b'[';
    std::fs::write(&path, &bad).unwrap();
    let err = files::read_world_model(&path).unwrap_err();
    assert!(
        matches!(err, ReadError::Json { .. }) && err.to_string().contains("wm.json"),
        "{err}"
    );
    // A short row: the error names the field.
    let mut v: serde_json::Value = serde_json::from_slice(&good).unwrap();
    v["models"][1]["weights"][3].as_array_mut().unwrap().pop();
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    let err = files::read_world_model(&path).unwrap_err().to_string();
    assert!(
        err.contains("`models[1].weights[3]` has 7 entries, expected 8"),
        "{err}"
    );
    // Another version.
    let mut v: serde_json::Value = serde_json::from_slice(&good).unwrap();
    v["version"] = 2.into();
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    assert!(
        files::read_world_model(&path)
            .unwrap_err()
            .to_string()
            .contains("version")
    );
    // A missing file names itself.
    let err = files::read_world_model(&dir.join("none.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("none.json"), "{err}");
}

#[test]
fn checkpoint_restores_the_controller_exactly() {
    let dir = temp_dir("checkpoint");
    let path = dir.join("checkpoint.json");
    let preset = small_preset();
    let mut ctl = Controller::new(
        &preset,
        Ablation::default(),
        9,
        Start::Deploy(vec![model(0.1), model(0.2)]),
    );
    let gamma = |k: u64| {
        (0..6)
            .map(|m| 0.01 * ((k + m) as f64).sin())
            .collect::<Vec<f64>>()
    };
    let y_ref = [0.03, 0.0, 0.0, 0.0, 0.01, 0.0];
    for k in 0..37 {
        ctl.step(k, &gamma(k), &y_ref).unwrap();
    }
    files::write_checkpoint(&path, &files::checkpoint_of(&ctl, None)).unwrap();
    let mut restored = files::restore(&path, &preset).unwrap();
    for k in 37..200 {
        let a = ctl.step(k, &gamma(k), &y_ref).unwrap().1.to_vec();
        let b = restored.step(k, &gamma(k), &y_ref).unwrap().1.to_vec();
        assert_eq!(a, b, "tick {k}");
    }
    // Under another preset it is refused; with a changed number, too.
    let mut other = preset.clone();
    other.name = "other".into();
    assert!(
        files::restore(&path, &other)
            .unwrap_err()
            .to_string()
            .contains("written with preset `small`")
    );
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["state"]["u"][0] = 0.5.into();
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    assert!(matches!(
        files::restore(&path, &preset).unwrap_err(),
        ReadError::Checksum { .. }
    ));
}
