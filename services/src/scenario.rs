//! Scenario files (docs/FORMATS.md): a timeline of faults, goal and strategy changes, e-stop and
//! resume, and kills, in ticks from the run's first tick. The harness and the stack play the
//! same file the same way: faults go into the clock's book before the first tick, goal and
//! strategy changes into the aic's task, e-stop and resume into the HAL's, each acting at its
//! tick; kills (stack only) are the supervisor's.
//!
//! ```
//! let text = r#"
//! [[event]]
//! at = "10s"
//! for = "30s"
//! fault = { kind = "paralyse", leg = "L2" }
//!
//! [[event]]
//! at = "500 ticks"
//! goal = [3.0, 1.0]
//! "#;
//! let robot = hal::robot::RobotFile::open("phantomx").unwrap().0;
//! let s = services::scenario::Scenario::parse(std::path::Path::new("drill.toml"), text, &robot, 0.01).unwrap();
//! // In time order: the goal at tick 500, the paralysis at 10 s = tick 1000.
//! assert_eq!(s.events.iter().map(|e| e.tick).collect::<Vec<_>>(), [500, 1000]);
//! ```

use crate::faults::{Fault, FaultBook, LegMode};
use gait::num::Human;
use gait::reference::Strategy;
use ipc_schema::Process;
use ipc_schema::faults::FaultSource;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// What an event does.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// A fault for so many ticks (None: to the end of the run).
    Fault {
        /// The fault.
        fault: Fault,
        /// How long, ticks.
        ticks: Option<u64>,
    },
    /// A new goal, m, in the robot's frame at start (the odometry frame).
    Goal((f64, f64)),
    /// A new strategy (turngo or anygo).
    Strategy(Strategy),
    /// Emergency stop.
    EStop,
    /// Leave e-stop through the soft start.
    Resume,
    /// SIGKILL a process (the stack only: the supervisor restarts it).
    Kill(Process),
}

/// One event at its tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Ticks from the run's first tick.
    pub tick: u64,
    /// What happens.
    pub action: Action,
}

/// A scenario: its events, in time order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scenario {
    /// Free text.
    pub description: String,
    /// Every event, sorted by tick (in file order within a tick).
    pub events: Vec<Event>,
}

/// Why a scenario file cannot be played; it names the file, the line and the field.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("cannot read scenario {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not TOML of the scenario's form.
    #[error("scenario {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said (with line and column).
        message: String,
    },
    /// An event that cannot be played.
    #[error("scenario {path}, line {line}: event {index}: `{field}`: {message}")]
    Event {
        /// The file.
        path: PathBuf,
        /// The line the event starts at.
        line: usize,
        /// 1-based.
        index: usize,
        /// The field.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    description: String,
    #[serde(default)]
    event: Vec<toml::Spanned<EventFile>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EventFile {
    at: String,
    #[serde(rename = "for")]
    duration: Option<String>,
    fault: Option<FaultFile>,
    goal: Option<[f64; 2]>,
    strategy: Option<String>,
    estop: Option<bool>,
    resume: Option<bool>,
    kill: Option<String>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Numbers {
    One(f64),
    Three([f64; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultFile {
    kind: String,
    leg: Option<String>,
    mode: Option<String>,
    joint: Option<String>,
    nm: Option<f64>,
    velocity: Option<Numbers>,
    angular: Option<Numbers>,
    ms: Option<f64>,
    deg: Option<f64>,
    x: Option<f64>,
    y: Option<f64>,
}

/// A time or duration as scenarios and `gaitctl fault --for` write it: `90s`, `3m`, `250ms` or
/// `N ticks`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Span {
    /// Seconds (wall time for a freeze, simulated time otherwise).
    Seconds(f64),
    /// Clock ticks.
    Ticks(u64),
}

impl Span {
    /// Parses a span of zero or more.
    pub fn parse(s: &str) -> Result<Span, String> {
        let bad = || format!("`{s}`: expected a time like 90s, 3m, 250ms or `500 ticks`");
        let t = s.trim();
        let (num, unit) = t.split_at(t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len()));
        let num = num.trim();
        if matches!(unit.trim(), "tick" | "ticks") {
            return num.parse().map(Span::Ticks).map_err(|_| bad());
        }
        let v: f64 = num.parse().map_err(|_| bad())?;
        let scale = match unit.trim() {
            "ms" => 1e-3,
            "s" | "" => 1.0,
            "m" | "min" => 60.0,
            _ => return Err(bad()),
        };
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad());
        }
        Ok(Span::Seconds(v * scale))
    }

    /// In ticks of `dt` seconds.
    pub fn ticks(self, dt: f64) -> u64 {
        match self {
            Span::Ticks(n) => n,
            Span::Seconds(s) => (s / dt).round() as u64,
        }
    }

    /// In seconds, ticks being `dt` seconds.
    pub fn seconds(self, dt: f64) -> f64 {
        match self {
            Span::Ticks(n) => n as f64 * dt,
            Span::Seconds(s) => s,
        }
    }
}

/// `90s`, `3m`, `250ms` or `N ticks`, in ticks of `dt` seconds.
pub fn parse_ticks(s: &str, dt: f64) -> Result<u64, String> {
    Span::parse(s).map(|span| span.ticks(dt))
}

impl Scenario {
    /// Reads and checks a scenario file for `robot`, ticks of `dt` seconds.
    pub fn load(
        path: &Path,
        robot: &hal::robot::RobotFile,
        dt: f64,
    ) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.into(),
            source,
        })?;
        Self::parse(path, &text, robot, dt)
    }

    /// Parses and checks scenario text; `path` names it in errors.
    pub fn parse(
        path: &Path,
        text: &str,
        robot: &hal::robot::RobotFile,
        dt: f64,
    ) -> Result<Self, ScenarioError> {
        let file: File = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.into(),
            message: gait::num::humane(&e.to_string()),
        })?;
        let mut events = Vec::with_capacity(file.event.len());
        for (i, spanned) in file.event.iter().enumerate() {
            let line = text[..spanned.span().start].matches('\n').count() + 1;
            let fail = |field, message: String| ScenarioError::Event {
                path: path.into(),
                line,
                index: i + 1,
                field,
                message,
            };
            let e = spanned.get_ref();
            let tick = parse_ticks(&e.at, dt).map_err(|m| fail("at", m))?;
            let ticks = match &e.duration {
                Some(d) => Some(parse_ticks(d, dt).map_err(|m| fail("for", m))?.max(1)),
                None => None,
            };
            let action = action_of(e, ticks, robot).map_err(|(field, m)| fail(field, m))?;
            events.push(Event { tick, action });
        }
        let faults = events
            .iter()
            .filter(|e| matches!(e.action, Action::Fault { .. }))
            .count();
        if faults > ipc_schema::faults::FAULTS_MAX {
            return Err(ScenarioError::Parse {
                path: path.into(),
                message: format!(
                    "{faults} faults: a run holds at most {}",
                    ipc_schema::faults::FAULTS_MAX
                ),
            });
        }
        events.sort_by_key(|e| e.tick);
        Ok(Scenario {
            description: file.description,
            events,
        })
    }

    /// The scenario of one paralysis: `leg` held from `from` to `to` seconds (ticks of `dt`).
    pub fn paralysis(leg: usize, from: f64, to: f64, dt: f64) -> Self {
        let ticks = ((to - from) / dt).round();
        Scenario {
            description: String::new(),
            events: vec![Event {
                tick: (from / dt).round() as u64,
                action: Action::Fault {
                    fault: Fault::Paralyse {
                        leg,
                        mode: LegMode::Hold,
                    },
                    ticks: ticks.is_finite().then_some(ticks.max(1.0) as u64),
                },
            }],
        }
    }

    /// Its faults, in the book the clock starts with, stamped from `first_tick`.
    pub fn fault_book(&self, first_tick: u64) -> FaultBook {
        let mut book = FaultBook::default();
        for e in &self.events {
            if let Action::Fault { fault, ticks } = e.action {
                // A scenario holds at most as many faults as the table (checked at parse).
                let _ = book.add(fault, first_tick + e.tick, ticks, FaultSource::Scenario, 0);
            }
        }
        book
    }

    /// The goal and strategy changes, at their absolute ticks from `first_tick`.
    pub fn aim_changes(&self, first_tick: u64) -> Vec<(u64, Action)> {
        self.absolute(first_tick, |a| {
            matches!(a, Action::Goal(_) | Action::Strategy(_))
        })
    }

    /// The e-stops and resumes, at their absolute ticks.
    pub fn estops(&self, first_tick: u64) -> Vec<(u64, Action)> {
        self.absolute(first_tick, |a| matches!(a, Action::EStop | Action::Resume))
    }

    /// The kills, at their absolute ticks.
    pub fn kills(&self, first_tick: u64) -> Vec<(u64, Process)> {
        self.events
            .iter()
            .filter_map(|e| match e.action {
                Action::Kill(p) => Some((first_tick + e.tick, p)),
                _ => None,
            })
            .collect()
    }

    fn absolute(&self, first_tick: u64, keep: impl Fn(&Action) -> bool) -> Vec<(u64, Action)> {
        self.events
            .iter()
            .filter(|e| keep(&e.action))
            .map(|e| (first_tick + e.tick, e.action.clone()))
            .collect()
    }
}

type Field = (&'static str, String);

/// The one action an event names.
fn action_of(
    e: &EventFile,
    ticks: Option<u64>,
    robot: &hal::robot::RobotFile,
) -> Result<Action, Field> {
    let named = [
        e.fault.is_some(),
        e.goal.is_some(),
        e.strategy.is_some(),
        e.estop == Some(true),
        e.resume == Some(true),
        e.kill.is_some(),
    ];
    if named.iter().filter(|n| **n).count() != 1 {
        return Err((
            "event",
            "expected exactly one of fault, goal, strategy, estop = true, resume = true, kill"
                .into(),
        ));
    }
    if ticks.is_some() && e.fault.is_none() {
        return Err(("for", "only a fault lasts for a time".into()));
    }
    if let Some(f) = &e.fault {
        let fault = fault_of(f, robot)?;
        fault
            .validate(robot.legs.len(), robot.joint_count())
            .map_err(|err| ("fault", err.to_string()))?;
        let ticks = if matches!(fault, Fault::Turn { .. } | Fault::Push { .. }) {
            Some(1)
        } else {
            ticks
        };
        return Ok(Action::Fault { fault, ticks });
    }
    if let Some([x, y]) = e.goal {
        return if x.is_finite() && y.is_finite() {
            Ok(Action::Goal((x, y)))
        } else {
            Err((
                "goal",
                format!("[{}, {}]: expected finite metres", Human(x), Human(y)),
            ))
        };
    }
    if let Some(s) = &e.strategy {
        return match s.as_str() {
            "turngo" => Ok(Action::Strategy(Strategy::Turngo)),
            "anygo" => Ok(Action::Strategy(Strategy::Anygo)),
            other => Err(("strategy", format!("`{other}`: expected turngo or anygo"))),
        };
    }
    if e.estop == Some(true) {
        return Ok(Action::EStop);
    }
    if e.resume == Some(true) {
        return Ok(Action::Resume);
    }
    let name = e.kill.as_deref().unwrap_or_default();
    Process::from_name(name).map(Action::Kill).ok_or((
        "kill",
        format!("`{name}`: expected one of clock, hal, pose, aic, learner, sim"),
    ))
}

fn fault_of(f: &FaultFile, robot: &hal::robot::RobotFile) -> Result<Fault, Field> {
    let need = |field: &'static str, v: Option<f64>| {
        v.ok_or((field, format!("a {} fault needs `{field}`", f.kind)))
    };
    let one = |field: &'static str, v: &Option<Numbers>| match v {
        None => Ok(0.0),
        Some(Numbers::One(x)) => Ok(*x),
        Some(Numbers::Three(_)) => Err((
            field,
            "expected one number (a standard deviation)".to_string(),
        )),
    };
    let three = |field: &'static str, v: &Option<Numbers>| match v {
        None => Ok([0.0; 3]),
        Some(Numbers::Three(x)) => Ok(*x),
        Some(Numbers::One(_)) => Err((field, "expected [x, y, z]".to_string())),
    };
    let ticks_of = |ms: f64| {
        if (0.0..=640.0).contains(&ms) {
            Ok((ms / 10.0).round() as u32)
        } else {
            Err(("ms", format!("{ms}: expected 0..640 ms")))
        }
    };
    Ok(match f.kind.as_str() {
        "paralyse" => Fault::Paralyse {
            leg: robot
                .leg_index(f.leg.as_deref().unwrap_or_default())
                .map_err(|e| ("fault.leg", e.to_string()))?,
            mode: match f.mode.as_deref().unwrap_or("hold") {
                "hold" => LegMode::Hold,
                "limp" => LegMode::Limp,
                other => return Err(("fault.mode", format!("`{other}`: expected hold or limp"))),
            },
        },
        "pose-dropout" => Fault::PoseDropout,
        "pose-noise" => Fault::PoseNoise {
            velocity: one("fault.velocity", &f.velocity)?,
            angular: one("fault.angular", &f.angular)?,
        },
        "pose-bias" => Fault::PoseBias {
            velocity: three("fault.velocity", &f.velocity)?,
            angular: three("fault.angular", &f.angular)?,
        },
        "pose-latency" => Fault::PoseLatency {
            ticks: ticks_of(need("fault.ms", f.ms)?)?,
        },
        "feedback-latency" => Fault::FeedbackLatency {
            ticks: ticks_of(need("fault.ms", f.ms)?)?,
        },
        "torque-limit" => Fault::TorqueLimit {
            joint: robot
                .joint_index(f.joint.as_deref().unwrap_or_default())
                .map_err(|e| ("fault.joint", e.to_string()))?,
            nm: need("fault.nm", f.nm)?,
        },
        "turn" => Fault::Turn {
            rad: need("fault.deg", f.deg)?.to_radians(),
        },
        "push" => Fault::Push {
            x: f.x.unwrap_or(0.0),
            y: f.y.unwrap_or(0.0),
        },
        other => {
            return Err((
                "fault.kind",
                format!(
                    "`{other}`: expected paralyse, pose-dropout, pose-noise, pose-bias, pose-latency, feedback-latency, torque-limit, turn or push"
                ),
            ));
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> hal::robot::RobotFile {
        hal::robot::RobotFile::open("phantomx").unwrap().0
    }

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse(Path::new("s.toml"), text, &robot(), 0.01)
    }

    #[test]
    fn a_bad_event_is_named_by_file_line_and_field() {
        let text = "description = \"x\"\n\n[[event]]\nat = \"1s\"\ngoal = [1.0, 2.0]\n\n[[event]]\nat = \"2s\"\nfault = { kind = \"paralyse\", leg = \"L7\" }\n";
        let err = parse(text).unwrap_err().to_string();
        assert!(
            err.starts_with("scenario s.toml, line 7: event 2: `fault.leg`"),
            "{err}"
        );
        assert!(err.contains("unknown leg `L7`"), "{err}");
        let err = parse("[[event]]\nat = \"soon\"\nestop = true\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 1: event 1: `at`"), "{err}");
        let err = parse("[[event]]\nat = \"1s\"\nestop = true\nresume = true\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("exactly one of"), "{err}");
        let err = parse("[[event]]\nat = \"1s\"\nwhen = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `when`"), "{err}");
    }

    #[test]
    fn events_are_in_tick_order_and_faults_go_into_the_book() {
        let s = parse(
            "[[event]]\nat = \"2s\"\nkill = \"learner\"\n[[event]]\nat = \"100 ticks\"\nfor = \"50 ticks\"\nfault = { kind = \"pose-noise\", velocity = 0.1 }\n[[event]]\nat = \"3s\"\nfault = { kind = \"turn\", deg = 45.0 }\n",
        )
        .unwrap();
        assert_eq!(
            s.events.iter().map(|e| e.tick).collect::<Vec<_>>(),
            [100, 200, 300]
        );
        let book = s.fault_book(1000);
        let e = book.table().entries();
        assert_eq!((e[0].start_tick, e[0].end_tick), (1100, 1150));
        assert_eq!((e[1].start_tick, e[1].end_tick), (1300, 1301));
        assert_eq!(s.kills(1000), vec![(1200, Process::Learner)]);
    }
}
