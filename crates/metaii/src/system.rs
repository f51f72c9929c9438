//! `metaii system`: flags to [`metaii_api::system::Request`], the report printed.

use crate::inputs::{print_json, quantity};
use anyhow::Result;
use metaii_api::system;
use metaii_api::system::{Report, Request};
use optics_core::units::Dimension;

/// Arguments of `metaii system`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name: paper-real (default), paper-ar.
    #[arg(long)]
    pub system: Option<String>,
    /// Override the display-to-array gap, e.g. `5.6mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub gap: Option<String>,
    /// Override the eye relief, e.g. `46mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub relief: Option<String>,
    /// Override the pupil diameter, e.g. `3mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub pupil: Option<String>,
    /// Depth layers for the look-up-table size.
    #[arg(long, default_value_t = 8)]
    pub layers: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    /// The library request these flags ask for.
    pub fn request(&self) -> Result<Request> {
        let len = |flag: &str, v: &Option<String>| v.as_deref().map(|t| quantity(flag, t, Dimension::Length)).transpose();
        Ok(Request {
            system: self.system.clone(),
            gap: len("--gap", &self.gap)?,
            relief: len("--relief", &self.relief)?,
            pupil: len("--pupil", &self.pupil)?,
            layers: self.layers,
        })
    }
}

/// Run `metaii system`.
pub fn run(a: Args) -> Result<()> {
    let report: Report = system::run(&a.request()?, &crate::context(&metaii_api::Silent))?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn the_flag_defaults_are_the_request_defaults() {
        assert_eq!(Cli::parse_from(["system"]).args.request().unwrap(), Request::default());
    }
}
