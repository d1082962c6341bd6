//! `gaitctl report RUN --out DIR`: the paper's figures from a recording, as PNG and SVG, an
//! index.html that links them, and figures.json with the data each figure draws.

use crate::error::CliError;
use clap::Args;
use experiment::figures;
use indicatif::{ProgressBar, ProgressStyle};
use services::record::figures::FigureChoice;
use std::path::PathBuf;

/// `gaitctl report`.
#[derive(Args)]
pub struct ReportArgs {
    /// A recording: one MCAP file, or a run's directory.
    pub run: PathBuf,
    /// Where the figures go.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// Fig. 3's leg (its coxa/femur plane).
    #[arg(long, default_value = "R2")]
    pub leg: String,
    /// Fig. 6's joint, e.g. "R2 femur".
    #[arg(long, default_value = "R2 femur")]
    pub joint: String,
}

fn choice(a: &ReportArgs) -> Result<FigureChoice, CliError> {
    let legs = gait::sensors::LEGS;
    let leg = legs.iter().position(|l| *l == a.leg).ok_or_else(|| {
        CliError::input(format!(
            "--leg {}: expected one of {}",
            a.leg,
            legs.join(", ")
        ))
    })?;
    let joint = (0..legs.len() * 3)
        .find(|&n| gait::sensors::joint_name(n) == a.joint)
        .ok_or_else(|| {
            CliError::input(format!(
                "--joint {}: expected a leg and coxa, femur or tibia, e.g. \"R2 femur\"",
                a.joint
            ))
        })?;
    Ok(FigureChoice {
        leg,
        joint,
        ..FigureChoice::default()
    })
}

/// Runs `gaitctl report`.
pub fn run(a: ReportArgs) -> Result<(), CliError> {
    let choice = choice(&a)?;
    let files = services::record::reader::files_of(&a.run)?;
    let bar = ProgressBar::new(figures::steps(files.len()) as u64).with_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").expect("a valid template"),
    );
    let drawn = figures::draw_report(&a.run, &a.out, &choice, |step| {
        match step {
            figures::Step::Reading(p) => bar.set_message(format!("reading {}", p.display())),
            figures::Step::Drawing(name) => bar.set_message(format!("drawing {name}")),
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    for line in &drawn.missing {
        println!("{line}");
    }
    println!(
        "report of {} in {}: {} figures, index.html, figures.json",
        a.run.display(),
        a.out.display(),
        drawn.figures
    );
    Ok(())
}
