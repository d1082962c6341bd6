//! Algorithm 1 (the track stage) over a recorded trace, streaming row by row
//! (`gaitctl offline`): sensors and references in, commands out, written whole or not at all.
//!
//! The trace is CSV with the header `gamma_0..gamma_{M-1},yref_0..yref_{M-1}`, one row per
//! 10 ms tick; the commands are CSV with the header `k,phase,segment,v_0..v_{N-1}`.

use crate::error::{InputError, OutputError};
use crate::numfmt::write_f64;
use gait::{Controller, ForwardModel, Preset, Start};
use hal::robot::RobotFile;
use services::atomic::AtomicFile;
use services::process::aic::SensorLimits;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What the offline runner runs.
pub struct OfflineConfig<'a> {
    /// The world model's file (docs/FORMATS.md).
    pub world_model: &'a Path,
    /// The trace.
    pub trace: &'a Path,
    /// Where the commands go.
    pub out: &'a Path,
    /// The preset the world model was learned under.
    pub preset: &'a Preset,
    /// Table I's ablation.
    pub ablation: gait::Ablation,
    /// The robot whose `[sensors]` ranges the trace's readings must lie in.
    pub robot: &'a RobotFile,
}

/// Why the offline runner stopped; nothing was written.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The world model or the trace is not what was expected.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The commands could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Runs the controller over `cfg.trace`; returns the ticks written into `cfg.out`.
///
/// ```no_run
/// let preset = services::presets::load("phantomx-sim").unwrap();
/// let (robot, _) = hal::robot::RobotFile::open("phantomx").unwrap();
/// let ticks = experiment::offline::run(&experiment::offline::OfflineConfig {
///     world_model: "examples/world_model.json".as_ref(),
///     trace: "examples/trace.csv".as_ref(),
///     out: "commands.csv".as_ref(),
///     preset: &preset,
///     ablation: gait::Ablation::default(),
///     robot: &robot,
/// })
/// .unwrap();
/// println!("{ticks} ticks");
/// ```
pub fn run(cfg: &OfflineConfig) -> Result<u64, OfflineError> {
    let models = read_models(cfg.world_model, cfg.preset)?;
    let mut trace = Trace::open(cfg.trace, cfg.preset.sizes.m)?;
    let limits = SensorLimits::of(cfg.robot, cfg.preset.hyper.dt);
    let mut out = Commands::create(cfg.out, cfg.preset.sizes.n)?;
    let mut ctl = Controller::new(cfg.preset, cfg.ablation, 0, Start::Deploy(models));
    let m = cfg.preset.sizes.m;
    let (mut gamma, mut y_ref) = (vec![0.0; m], vec![0.0; m]);
    let mut k = 0u64;
    while let Some(line) = trace.next_row(&limits, &mut gamma, &mut y_ref)? {
        let (observed, v) = ctl
            .step(k, &gamma, &y_ref)
            .map_err(|e| line_error(cfg.trace, line, e))?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(line_error(
                cfg.trace,
                line,
                format!(
                    "the command for tick {k} is not finite (v_{i} = {}): the world model or the trace drives the controller out of range; nothing was written",
                    v[i]
                ),
            )
            .into());
        }
        out.row(k, observed.angle, observed.phase.segment, v)?;
        k += 1;
    }
    out.finish()?;
    Ok(k)
}

/// The world model's models, checked against the preset's sizes.
fn read_models(path: &Path, preset: &Preset) -> Result<Vec<ForwardModel>, InputError> {
    let (wm, models) = services::files::read_world_model(path)?;
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    if (wm.n, wm.m, wm.c) != (n, m, c) {
        return Err(InputError::file(
            path,
            format!(
                "the world model has N = {}, M = {}, C = {}, expected N = {n}, M = {m}, C = {c} for preset `{}`",
                wm.n, wm.m, wm.c, preset.name
            ),
        ));
    }
    if models.is_empty() {
        return Err(InputError::file(path, "the world model holds no models"));
    }
    Ok(models)
}

fn line_error(path: &Path, line: u64, message: impl ToString) -> InputError {
    InputError::Line {
        path: path.into(),
        line,
        message: message.to_string(),
    }
}

/// A trace being read: its header checked, then one row per tick.
struct Trace {
    path: PathBuf,
    reader: csv::Reader<std::fs::File>,
    record: csv::ByteRecord,
    columns: Vec<String>,
}

impl Trace {
    /// Opens `path` and checks its header for `m` modalities.
    fn open(path: &Path, m: usize) -> Result<Trace, InputError> {
        let reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_path(path)
            .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
        let columns = (0..m)
            .map(|i| format!("gamma_{i}"))
            .chain((0..m).map(|i| format!("yref_{i}")))
            .collect();
        let mut t = Trace {
            path: path.into(),
            reader,
            record: csv::ByteRecord::new(),
            columns,
        };
        if !t.read()? {
            return Err(InputError::file(path, "empty file, expected a header line"));
        }
        let header: Vec<&[u8]> = t.record.iter().collect();
        let matches = header.len() == t.columns.len()
            && header
                .iter()
                .zip(&t.columns)
                .all(|(h, e)| h.trim_ascii() == e.as_bytes());
        if !matches {
            return Err(line_error(
                path,
                1,
                format!(
                    "header has {} columns, expected the {} columns gamma_0..gamma_{},yref_0..yref_{}",
                    header.len(),
                    2 * m,
                    m - 1,
                    m - 1
                ),
            ));
        }
        Ok(t)
    }

    fn read(&mut self) -> Result<bool, InputError> {
        self.reader
            .read_byte_record(&mut self.record)
            .map_err(|e| InputError::file(&self.path, e))
    }

    /// The next row into `gamma` and `y_ref`, each value finite and within the robot's
    /// plausible range; its line, or `None` at the end.
    fn next_row(
        &mut self,
        limits: &SensorLimits,
        gamma: &mut [f64],
        y_ref: &mut [f64],
    ) -> Result<Option<u64>, InputError> {
        if !self.read()? {
            return Ok(None);
        }
        let m = gamma.len();
        let line = self.record.position().map_or(0, |p| p.line());
        let here = |message: String| line_error(&self.path, line, message);
        if self.record.len() != 2 * m {
            return Err(here(format!(
                "{} columns, expected {}",
                self.record.len(),
                2 * m
            )));
        }
        for (i, field) in self.record.iter().enumerate() {
            let value = std::str::from_utf8(field)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite());
            let Some(value) = value else {
                return Err(here(format!(
                    "column {} ({}) is `{}`, expected a finite number",
                    i + 1,
                    self.columns[i],
                    String::from_utf8_lossy(field)
                )));
            };
            // A finite reading no sensor can make (1e308) would saturate the gait for good.
            let bound = limits.gamma_bound(i % m);
            if value.abs() > bound {
                return Err(here(format!(
                    "column {} ({}) is {value:e}, outside the plausible ±{bound} of the robot file's [sensors]",
                    i + 1,
                    self.columns[i],
                )));
            }
            if i < m {
                gamma[i] = value
            } else {
                y_ref[i - m] = value
            }
        }
        Ok(Some(line))
    }
}

/// The commands' file, written whole or not at all.
struct Commands {
    path: PathBuf,
    file: AtomicFile,
}

impl Commands {
    fn create(path: &Path, n: usize) -> Result<Commands, OutputError> {
        let file = AtomicFile::create(path).map_err(|source| OutputError::Io {
            path: path.into(),
            source,
        })?;
        let mut c = Commands {
            path: path.into(),
            file,
        };
        let mut header = String::from("k,phase,segment");
        for i in 0..n {
            header += &format!(",v_{i}");
        }
        header += "\n";
        c.io(|w| w.write_all(header.as_bytes()))?;
        Ok(c)
    }

    fn io(
        &mut self,
        f: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<(), OutputError> {
        f(self.file.writer()).map_err(|source| OutputError::Io {
            path: self.path.clone(),
            source,
        })
    }

    fn row(&mut self, k: u64, phase: f64, segment: usize, v: &[f64]) -> Result<(), OutputError> {
        self.io(|w| {
            write!(w, "{k},")?;
            write_f64(w, phase)?;
            write!(w, ",{segment}")?;
            for &x in v {
                w.write_all(b",")?;
                write_f64(w, x)?;
            }
            w.write_all(b"\n")
        })
    }

    fn finish(self) -> Result<(), OutputError> {
        let path = self.path;
        self.file
            .finish()
            .map_err(|source| OutputError::Io { path, source })
    }
}
