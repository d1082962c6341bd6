//! The world-model format is readable outside Rust: an independent reader in standard-library
//! Python (the one of docs/FORMATS.md) recomputes the checksum of a file this project wrote.

use gait::ForwardModel;
use gait::world_model::WorldModel;
use nalgebra::DMatrix;
use std::process::Command;

const READER: &str = r#"
import json, struct, sys, zlib
wm = json.load(open(sys.argv[1]))
crc = 0
for f in wm["models"]:
    for key in ("base_gait", "bias", "weights"):
        for row in f[key]:
            crc = zlib.crc32(struct.pack(f"<{len(row)}d", *row), crc)
print(f"crc32:{crc:08x}")
print(len(wm["models"]), len(wm["models"][0]["weights"]), len(wm["models"][0]["weights"][0]))
"#;

#[test]
fn python_recomputes_the_checksum() {
    let dir = services::testing::TempDir::new("aicgait-py");
    let path = dir.join("wm.json");
    let model = |s: f64| {
        let w = DMatrix::from_fn(24, 8, |i, j| {
            ((i * 8 + j) as f64 * s).sin() * 1e-3 - 1.0 / 3.0
        });
        ForwardModel::new((2, 6, 4), vec![s; 8], vec![-s; 24], w).unwrap()
    };
    services::files::write_world_model(
        &path,
        &WorldModel::from_models((2, 6, 4), &[model(0.3), model(0.7)], None),
    )
    .unwrap();
    let out = Command::new("python3")
        .arg("-c")
        .arg(READER)
        .arg(&path)
        .output()
        .expect("python3 is on the machine");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let (written, _) = services::files::read_world_model(&path).unwrap();
    assert_eq!(lines.next(), written.checksum.as_deref());
    assert_eq!(lines.next(), Some("2 24 8"));
}
