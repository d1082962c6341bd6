//! `gaitctl` as the whole-system tests run it: the same tiny main as tools/src/main.rs.

fn main() -> std::process::ExitCode {
    tools::main()
}
