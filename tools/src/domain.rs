//! `gaitctl domain config`: a stack's domain as iceoryx2's own tools see it.

use crate::args::DomainArg;
use crate::error::CliError;
use clap::Subcommand;

/// `gaitctl domain`.
#[derive(Subcommand)]
pub enum DomainCommand {
    /// Print the domain's iceoryx2 configuration (iceoryx2.toml): with it iceoryx2's CLI
    /// (`iox2 service list`, `iox2 node list`, `iox2 service hz`) sees the stack's services.
    Config(DomainArg),
}

/// `gaitctl domain …`.
pub fn run(cmd: DomainCommand) -> Result<(), CliError> {
    match cmd {
        DomainCommand::Config(a) => {
            print!("{}", a.domain()?.iceoryx2_toml());
            Ok(())
        }
    }
}
