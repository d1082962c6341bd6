//! The `learner` process: turns an increment's babbling samples into its model (it only fits;
//! the stage machine is the aic's). The period-sample service keeps the increment's samples in
//! its history, so a learner that starts late or restarts recovers what it missed; samples are
//! deduplicated by (increment, index).

use super::bus::Bus;
use super::config::StackConfig;
use super::cpg::bus_domain;
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use crate::tasks::learner::LearnerTask;
use ipc_schema::Process;
use ipc_schema::frames::{ModelFrame, PeriodSample};
use std::time::Duration;

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let preset = cfg.preset()?;
    let sizes = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    let bus = Bus::open(&bus_domain(cfg)?, Process::Learner)?;
    let samples = bus.inbox::<PeriodSample>()?;
    let models_out = bus.outbox::<ModelFrame>(&[Process::Aic])?;
    let wake = bus.wake(Process::Learner.name())?;
    let mut health = Health::new(&bus, Process::Learner)?;
    let mut task = LearnerTask::new(sizes, preset.bootstrap.ridge);
    // The next sample expected: (increment, index).
    let mut expected: Option<(u32, u32)> = None;
    let mut sample = Box::<PeriodSample>::default();
    while !stopping() {
        if !samples.recv_into(&mut sample)? {
            models_out.refresh();
            health.publish_due();
            wake.wait(Duration::from_millis(50));
            continue;
        }
        let key = (sample.increment, sample.index);
        match expected {
            Some(e) if key < e => continue, // already taken (history replay)
            Some(e) if key != e && sample.index != 0 => {
                eprintln!(
                    "learner: sample {} of increment {} is missing; refitting from the next increment",
                    e.1, e.0
                );
                health.rejected();
                expected = None;
                continue;
            }
            None if sample.index != 0 => continue, // joined mid-increment with no history
            _ => {}
        }
        expected = Some(if sample.last == 1 {
            (sample.increment + 1, 0)
        } else {
            (sample.increment, sample.index + 1)
        });
        let t0 = monotonic_ns();
        match task.on_sample(&sample) {
            Ok(Some((frame, report))) => {
                models_out.send(frame)?;
                eprintln!(
                    "learner: model {} fitted from {} samples in {:.1} ms (heading R² {:.2} cross-validated)",
                    report.increment, report.samples, report.fit_ms, report.heading_r2
                );
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("learner: {e}");
                health.rejected();
            }
        }
        health.handled(sample.tick, monotonic_ns() - t0);
        health.publish_due();
    }
    Ok(())
}
