//! `gaitctl offline`: Algorithm 1 over a recorded trace, streaming row by row.

use crate::error::CliError;
use crate::numfmt::write_f64;
use clap::Args;
use gait::{Controller, Start};
use services::atomic::AtomicFile;
use std::io::Write;
use std::path::PathBuf;

/// `gaitctl offline`.
#[derive(Args)]
pub struct OfflineArgs {
    /// World model JSON (docs/FORMATS.md).
    #[arg(long, value_name = "WM.json")]
    pub world_model: PathBuf,
    /// Recorded trace: gamma_0..gamma_{M-1},yref_0..yref_{M-1}, one row per tick.
    #[arg(long, value_name = "IN.csv")]
    pub trace: PathBuf,
    /// Commands, one row per tick; written whole or not at all.
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,
    /// Preset: phantomx-sim, daisy, or a path to a preset TOML file.
    #[arg(
        long,
        default_value = "phantomx-sim",
        value_name = "phantomx-sim|daisy|FILE.toml"
    )]
    pub preset: String,
    /// Table I ablation: closed-multi, closed-single, open-multi, open-single, open-loop-literal-multi.
    #[arg(long, default_value = "closed-multi")]
    pub ablation: gait::Ablation,
    /// The robot whose `[sensors]` ranges the trace's readings must lie in.
    #[command(flatten)]
    pub robot: crate::args::RobotArg,
}

/// Runs `gaitctl offline`.
pub fn run(a: OfflineArgs) -> Result<(), CliError> {
    let (wm_path, trace, out, ablation) = (&a.world_model, &a.trace, &a.out, a.ablation);
    let preset = services::presets::load(&a.preset)?;
    let (robot, _) = a.robot.load()?;
    let limits = services::process::aic::SensorLimits::of(&robot, preset.hyper.dt);
    let (wm, models) = services::files::read_world_model(wm_path)?;
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    if (wm.n, wm.m, wm.c) != (n, m, c) {
        return Err(CliError::input(format!(
            "{}: the world model has N = {}, M = {}, C = {}, expected N = {n}, M = {m}, C = {c} for preset `{}`",
            wm_path.display(),
            wm.n,
            wm.m,
            wm.c,
            preset.name
        )));
    }
    if models.is_empty() {
        return Err(CliError::input(format!(
            "{}: the world model holds no models",
            wm_path.display()
        )));
    }
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_path(trace)
        .map_err(|e| CliError::input(format!("cannot read {}: {e}", trace.display())))?;
    let mut record = csv::ByteRecord::new();
    let here = |line: u64| format!("{}, line {line}", trace.display());
    let read = |reader: &mut csv::Reader<std::fs::File>, record: &mut csv::ByteRecord| {
        reader
            .read_byte_record(record)
            .map_err(|e| CliError::input(format!("{}: {e}", trace.display())))
    };
    if !read(&mut reader, &mut record)? {
        return Err(CliError::input(format!(
            "{}: empty file, expected a header line",
            trace.display()
        )));
    }
    let expected: Vec<String> = (0..m)
        .map(|i| format!("gamma_{i}"))
        .chain((0..m).map(|i| format!("yref_{i}")))
        .collect();
    let header: Vec<&[u8]> = record.iter().collect();
    if header.len() != expected.len()
        || header
            .iter()
            .zip(&expected)
            .any(|(h, e)| h.trim_ascii() != e.as_bytes())
    {
        return Err(CliError::input(format!(
            "{}: header has {} columns, expected the {} columns gamma_0..gamma_{},yref_0..yref_{}",
            here(1),
            header.len(),
            2 * m,
            m - 1,
            m - 1
        )));
    }

    let mut file = AtomicFile::create(out)
        .map_err(|e| CliError::other(format!("cannot create {}: {e}", out.display())))?;
    let w = file.writer();
    let write_err =
        |e: std::io::Error| CliError::other(format!("cannot write {}: {e}", out.display()));
    write!(w, "k,phase,segment").map_err(write_err)?;
    for i in 0..n {
        write!(w, ",v_{i}").map_err(write_err)?;
    }
    w.write_all(b"\n").map_err(write_err)?;

    let mut ctl = Controller::new(&preset, ablation, 0, Start::Deploy(models));
    let (mut gamma, mut y_ref) = (vec![0.0; m], vec![0.0; m]);
    let mut k = 0u64;
    while read(&mut reader, &mut record)? {
        let line = record.position().map_or(k + 2, |p| p.line());
        if record.len() != 2 * m {
            return Err(CliError::input(format!(
                "{}: {} columns, expected {}",
                here(line),
                record.len(),
                2 * m
            )));
        }
        for (i, field) in record.iter().enumerate() {
            let value = std::str::from_utf8(field)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok());
            let value = match value {
                Some(v) if v.is_finite() => v,
                _ => {
                    return Err(CliError::input(format!(
                        "{}: column {} ({}) is `{}`, expected a finite number",
                        here(line),
                        i + 1,
                        expected[i],
                        String::from_utf8_lossy(field)
                    )));
                }
            };
            // A finite reading no sensor can make (1e308) would saturate the gait for good.
            let bound = limits.gamma_bound(i % m);
            if value.abs() > bound {
                return Err(CliError::input(format!(
                    "{}: column {} ({}) is {value:e}, outside the plausible ±{bound} of the robot file's [sensors]",
                    here(line),
                    i + 1,
                    expected[i],
                )));
            }
            if i < m {
                gamma[i] = value
            } else {
                y_ref[i - m] = value
            }
        }
        let (observed, v) = ctl
            .step(k, &gamma, &y_ref)
            .map_err(|e| CliError::input(format!("{}: {e}", here(line))))?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(CliError::input(format!(
                "{}: the command for tick {k} is not finite (v_{i} = {}): the world model or the trace drives the controller out of range; nothing was written",
                here(line),
                v[i]
            )));
        }
        write!(w, "{k},").map_err(write_err)?;
        write_f64(w, observed.angle).map_err(write_err)?;
        write!(w, ",{}", observed.phase.segment).map_err(write_err)?;
        for &x in v {
            w.write_all(b",").map_err(write_err)?;
            write_f64(w, x).map_err(write_err)?;
        }
        w.write_all(b"\n").map_err(write_err)?;
        k += 1;
    }
    file.finish()
        .map_err(|e| CliError::other(format!("cannot write {}: {e}", out.display())))?;
    eprintln!("gaitctl offline: {k} ticks -> {}", out.display());
    Ok(())
}
