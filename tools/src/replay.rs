//! `gaitctl replay RUN`: the controller re-run over a recording's logged inputs.

use crate::error::CliError;
use clap::Args;
use gait::Ablation;
use services::replay;
use std::path::PathBuf;

/// `gaitctl replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// A recording: one MCAP file, or a run's directory (`gaitctl up --record DIR`).
    pub run: PathBuf,
    /// Check every logged command bit for bit (and every command caught on the bus); names
    /// the first tick that differs and what differs; exit status 1 if one does, or if the
    /// recording is damaged (each damaged chunk named). A file cut short (a killed recorder)
    /// passes over its complete chunks, and is said to be cut.
    #[arg(long, conflicts_with_all = ["preset", "ablation"])]
    pub verify: bool,
    /// Counterfactual: re-run under this preset (name or file) instead of the logged one.
    #[arg(long)]
    pub preset: Option<String>,
    /// Counterfactual: re-run under this ablation instead of the logged one.
    #[arg(long)]
    pub ablation: Option<Ablation>,
    /// Where the counterfactual recording goes.
    #[arg(long, value_name = "FILE.mcap", default_value = "counterfactual.mcap")]
    pub out: PathBuf,
    #[command(flatten)]
    pub json: crate::args::JsonArg,
}

/// Runs `gaitctl replay`.
pub fn run(a: ReplayArgs) -> Result<(), CliError> {
    if a.verify {
        let v = replay::verify(&a.run)?;
        crate::output::print(a.json, &v, |v| {
            let (first, last) = v.ticks.unwrap_or((0, 0));
            let mut s = format!(
                "verified: {} commands (ticks {first}..={last}) re-computed bit for bit over {} start(s) of the aic, {} model offers; {} commands caught on the bus agree\n",
                v.commands, v.incarnations, v.offers, v.bus_commands
            );
            if v.unlogged > 0 {
                s += &format!(
                    "{} ticks have no logged command: an aic was killed before its log reached the disk\n",
                    v.unlogged
                );
            }
            for line in v.problems() {
                s += &format!("not checked: {line}\n");
            }
            s
        });
        if !v.is_intact() {
            return Err(CliError::other(format!(
                "{} is damaged: what it holds cannot all be verified",
                a.run.display()
            )));
        }
        return Ok(());
    }
    if a.preset.is_none() && a.ablation.is_none() {
        return Err(CliError::input(
            "replay needs --verify, or --preset and/or --ablation for a counterfactual re-run",
        ));
    }
    let preset = a
        .preset
        .as_deref()
        .map(services::presets::load)
        .transpose()?;
    let command = format!(
        "gaitctl replay {} --preset {} --ablation {}",
        a.run.display(),
        a.preset.as_deref().unwrap_or("(logged)"),
        a.ablation.map_or("(logged)".into(), |x| x.to_string())
    );
    let info = services::record::RunInfo::new("replay", &command).with("replayed", a.run.display());
    let c = replay::counterfactual(&a.run, preset.as_ref(), a.ablation, &a.out, info)?;
    crate::output::print(a.json, &c, |c| {
        format!(
            "{} commands re-computed into {}; {} differ from the logged ones{}\n",
            c.commands,
            c.out,
            c.differing,
            c.first_difference
                .map_or(String::new(), |k| format!(", the first at tick {k}"))
        )
    });
    Ok(())
}
