//! `metaii`: design, simulate, render and view metalens-array integral-imaging near-eye displays.
//!
//! The command-line contract is in docs/cli.md: every command takes `--json` (one JSON object on stdout),
//! writes files only under `--out DIR`, and exits with code 2 and a one-line message naming the bad field
//! or file on bad input.

mod bench;
mod demo;
mod design;
mod fig2;
mod gds;
mod inputs;
mod progress;
mod propagate;
mod rcwa;
mod rcwa_study;
mod render;
mod serve;
mod study;
mod sweep;
mod system;
mod view;
mod view_study;

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

/// metaii: metalens-array integral-imaging near-eye display toolkit.
#[derive(Parser, Debug)]
#[command(name = "metaii", version, about, long_about = None)]
struct Cli {
    /// More log output on stderr (-v info, -vv debug, -vvv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// The most memory a command may need by its estimate before it is refused, e.g. `4GB`, `512MiB`
    /// (default: half the machine's memory).
    #[arg(long, global = true)]
    max_memory: Option<String>,
    /// The longest a command may run by its estimate before it is refused, e.g. `90s`, `10min`, `2h`, or
    /// `none` (default 60 s).
    #[arg(long, global = true)]
    max_time: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Derived first-order properties of a display system (CDP, FOV, resolution, eyebox, depth of field).
    System(system::Args),
    /// Benchmarks (`metaii bench fft`).
    Bench {
        #[command(subcommand)]
        what: bench::What,
    },
    /// The metalens array simulated end to end: the paper's Fig. 2e-h (focal length, DOF, PSF, MTF).
    Fig2(fig2::Args),
    /// One lens propagated to a distance by the planner's method, with its reasoning (`--explain`), an
    /// accuracy target met by refinement (`--accuracy`) and a Rayleigh-Sommerfeld check (`--reference`).
    Propagate(propagate::Args),
    /// One nanopillar cell by RCWA: zero-order transmission and phase against the empty cell.
    Rcwa(rcwa::Args),
    /// The nanopillar phase/amplitude library: a width sweep by RCWA at each wavelength and the discrete set.
    Library(rcwa::LibraryArgs),
    /// The lens array that `fig2 --lens library` simulates, as a GDSII layout for lithography, checked.
    Gds(gds::Args),
    /// Render an elemental image array by the voxel-pixel look-up table.
    Render(render::Args),
    /// The retinal image of a scene shown on the display, for an eye at an accommodation and view angle.
    View(view::Args),
    /// The paper's focus-cue and motion-parallax experiment (Fig. 3; `--mode ar` for Fig. 4's set-up).
    FocusCue(view::FocusArgs),
    /// Resolution as the eye sees it: the ring target and PPD (Fig. 5a), through-focus modulation, the eyebox
    /// against lens F-number (Sec. S6).
    Resolution(view_study::ResolutionArgs),
    /// The paper's next designs by optimisation (`metaii design field`: a field-corrected edge lens;
    /// `metaii design pillars`: every cell's pillar chosen for the three colours).
    Design {
        #[command(subcommand)]
        what: design::What,
    },
    /// The display explored live in a browser: `metaii serve`, then open the printed address.
    Serve(serve::Args),
    /// Everything on the built-in paper systems, with figures and a summary report.
    Demo(demo::Args),
    /// Accuracy-against-time studies (`metaii study propagation`).
    Study {
        #[command(subcommand)]
        what: study::What,
    },
    /// Design-space and tolerance sweeps: shards, resume, merge (`metaii sweep merge DIR`), Slurm arrays.
    Sweep(sweep::Args),
}

/// An error caused by what the user gave (exit code 2), as opposed to a failure while working (exit code 1).
#[derive(Debug)]
pub struct BadInput(pub String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadInput {}

/// Wrap any error as bad input.
pub fn bad_input(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.to_string()))
}

fn main() -> ExitCode {
    std::panic::set_hook(Box::new(|info| {
        let msg = info.payload().downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| info.payload().downcast_ref::<String>().cloned());
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("metaii: internal error{at}: {} (please report this)", msg.unwrap_or_default().replace('\n', " "));
    }));
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand)
            {
                let _ = e.print();
                return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand { ExitCode::from(2) } else { ExitCode::SUCCESS };
            }
            let text = e.render().to_string();
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            let mut first = lines.next().unwrap_or("invalid arguments").trim_start_matches("error: ").to_string();
            // "the following required arguments were not provided:" lists them on the lines below: keep them.
            if first.ends_with(':') {
                let listed: Vec<&str> = lines.take_while(|l| !l.starts_with("Usage:")).collect();
                first = format!("{} {}", first, listed.join(", "));
            }
            eprintln!("metaii: {first}");
            return ExitCode::from(2);
        }
    };
    init_tracing(cli.verbose);
    remove_temporaries_on_signals();
    if let Some(m) = &cli.max_memory {
        match metaii_api::memory::parse_bytes("--max-memory", m) {
            Ok(b) => {
                let _ = MAX_MEMORY.set(b);
            }
            Err(e) => {
                eprintln!("metaii: {e}");
                return ExitCode::from(2);
            }
        }
    }
    if let Some(t) = &cli.max_time {
        match metaii_api::work::parse_limit("--max-time", t) {
            Ok(s) => {
                let _ = MAX_TIME.set(s);
            }
            Err(e) => {
                eprintln!("metaii: {e}");
                return ExitCode::from(2);
            }
        }
    }
    let result = match cli.command {
        Command::System(a) => system::run(a),
        Command::Bench { what } => bench::run(what),
        Command::Fig2(a) => fig2::run(a),
        Command::Propagate(a) => propagate::run(a),
        Command::Render(a) => render::run(a),
        Command::Rcwa(a) => rcwa::run(a),
        Command::Library(a) => rcwa::library(a),
        Command::Gds(a) => gds::run(a),
        Command::View(a) => view::run(a),
        Command::FocusCue(a) => view::focus_run(a),
        Command::Resolution(a) => view_study::resolution(a),
        Command::Design { what } => design::run(what),
        Command::Serve(a) => serve::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Study { what } => study::run(what),
        Command::Sweep(a) => sweep::run(a),
    };
    match result {
        Ok(()) => {
            let _ = std::io::stdout().flush();
            ExitCode::SUCCESS
        }
        Err(e) => {
            let input = |c: &(dyn std::error::Error + 'static)| {
                c.is::<BadInput>() || c.downcast_ref::<metaii_api::Error>().is_some_and(|e| e.is_input())
            };
            let code = if e.chain().any(input) { 2 } else { 1 };
            eprintln!("metaii: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::from(code)
        }
    }
}

/// On SIGTERM, SIGINT or SIGHUP, remove the temporaries of the files being written, then exit as the signal
/// would (128 + its number): a stopped run leaves no partial file behind (kill -9 cannot be caught; the next
/// write of the same file removes what it left, `optics_core::io::atomic_write`).
fn remove_temporaries_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGTERM, SIGINT, SIGHUP]) else { return };
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            optics_core::io::remove_temporaries();
            std::process::exit(128 + sig);
        }
    });
}

/// `--max-memory`, once parsed.
static MAX_MEMORY: std::sync::OnceLock<u64> = std::sync::OnceLock::new();

/// `--max-time`, once parsed.
static MAX_TIME: std::sync::OnceLock<f64> = std::sync::OnceLock::new();

/// A command's context: the rayon pool, progress to `progress`, the `--max-memory` and `--max-time` limits.
pub fn context(progress: &dyn metaii_api::Progress) -> metaii_api::Context<'_> {
    let mut c = metaii_api::Context::new().with_progress(progress);
    if let Some(&m) = MAX_MEMORY.get() {
        c = c.with_max_memory(m);
    }
    if let Some(&t) = MAX_TIME.get() {
        c = c.with_max_time(t);
    }
    c
}

fn init_tracing(verbose: u8) {
    let level = match verbose {
        0 => tracing::Level::WARN,
        1 => tracing::Level::INFO,
        2 => tracing::Level::DEBUG,
        _ => tracing::Level::TRACE,
    };
    tracing_subscriber::fmt().with_max_level(level).with_writer(std::io::stderr).with_target(false).init();
}
