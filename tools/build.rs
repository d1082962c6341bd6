//! With the `mujoco` feature, gaitctl finds libmujoco where it was linked from
//! (`MUJOCO_DYNAMIC_LINK_DIR`, scripts/fetch-mujoco.sh): the directory goes in as its rpath,
//! so the binary runs without LD_LIBRARY_PATH.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
