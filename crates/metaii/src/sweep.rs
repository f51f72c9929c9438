//! `metaii sweep`: flags to [`metaii_sweep`] calls (run a shard, merge, emit Slurm scripts).

use crate::inputs::finish;
use anyhow::Result;
use metaii_sweep::{Options, Shard, Spec};
use std::path::{Path, PathBuf};

/// Arguments of `metaii sweep`.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    pub merge: Option<Merge>,
    /// The sweep spec (TOML; docs/sweeps.md).
    #[arg(required = true)]
    pub spec: Option<PathBuf>,
    /// The sweep folder (chunks, logs, the merged table).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Run shard k of n (`k/n`, 0 <= k < n); the default runs the whole sweep as one shard.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// Continue a shard that has chunks from an earlier (killed) run.
    #[arg(long)]
    pub resume: bool,
    /// Worker threads for the points (each point runs on one thread); 0: every core.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Write job scripts instead of running: `slurm` writes an sbatch array of `--shards` tasks and a merge job.
    #[arg(long, value_parser = ["slurm"])]
    pub emit: Option<String>,
    /// Shards of the emitted array.
    #[arg(long, default_value_t = 1)]
    pub shards: usize,
    /// CPUs per array task (`--cpus-per-task`).
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// A test hook: stop after writing this many chunks, as if killed.
    #[arg(long, hide = true)]
    pub stop_after_chunks: Option<usize>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `metaii sweep merge`.
#[derive(clap::Subcommand, Debug)]
pub enum Merge {
    /// Merge the shards of a sweep folder into `sweep.parquet` and `sweep.csv`.
    Merge {
        /// The sweep folder.
        dir: PathBuf,
        /// Write the table even if points are missing from the shards (they are listed either way).
        #[arg(long)]
        allow_missing: bool,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Analyse a shipped study's sweep folder: figures and a JSON summary into DIR/study.
    Study {
        /// `coverage` (data/sweeps/phase-coverage.toml) or `tolerance` (data/sweeps/tolerance.toml).
        #[arg(value_parser = ["coverage", "tolerance"])]
        what: String,
        /// The sweep folder.
        dir: PathBuf,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

fn sweep_err(e: metaii_sweep::Error) -> anyhow::Error {
    if e.is_input() { crate::bad_input(e) } else { anyhow::Error::new(e) }
}

/// Read and parse a spec file.
pub fn read_spec(path: &Path) -> Result<Spec> {
    let text = optics_core::io::read_text_bounded(path, optics_core::io::MAX_TEXT_FILE)
        .map_err(|e| crate::bad_input(format!("{}: {e}", path.display())))?;
    Spec::parse(&text, &path.display().to_string()).map_err(sweep_err)
}

pub fn run(a: Args) -> Result<()> {
    if let Some(Merge::Study { what, dir, json }) = a.merge {
        let figs = dir.join("study");
        return if what == "coverage" {
            let r = metaii_sweep::studies::phase_coverage(&dir, &figs).map_err(sweep_err)?;
            finish(json, &r, &[], || match r.best {
                Some((h, p, c)) => format!(
                    "{} cells; best smallest coverage {c:.3} x 2 pi at height {:.0} nm, period {:.0} nm; {} (height, period) reach 2 pi at every wavelength; figures in {}",
                    r.cells.len(),
                    h * 1e9,
                    p * 1e9,
                    r.full_coverage.len(),
                    figs.display()
                ),
                None => "no cells".into(),
            })
        } else {
            let r = metaii_sweep::studies::tolerance(&dir, &figs).map_err(sweep_err)?;
            finish(json, &r, &[], || {
                r.metrics
                    .iter()
                    .map(|m| {
                        format!(
                            "{}: mean {:.6e}, sd {:.3e}; dominant error: {} (R^2 {:.2} of the metric, {:.2} of its spread)",
                            m.metric,
                            m.mean,
                            m.sd,
                            m.dominant.as_deref().unwrap_or("none above the noise"),
                            m.r2,
                            m.spread_r2
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            })
        };
    }
    if let Some(Merge::Merge { dir, allow_missing, json }) = a.merge {
        let r = metaii_sweep::merge(&dir, allow_missing).map_err(sweep_err)?;
        let shown: Vec<String> = r.missing.iter().take(20).map(|i| i.to_string()).collect();
        let more = if r.missing.len() > 20 { ", ..." } else { "" };
        let warnings: Vec<String> =
            if r.missing.is_empty() { vec![] } else { vec![format!("{} points missing: {}{more}", r.missing.len(), shown.join(", "))] };
        return finish(json, &r, &warnings, || {
            format!(
                "merged {} rows ({} with errors) into {}",
                r.rows,
                r.errors,
                r.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
            )
        });
    }
    let (spec_path, out) = (a.spec.expect("clap requires SPEC"), a.out.expect("clap requires --out"));
    let spec = read_spec(&spec_path)?;
    if let Some(what) = a.emit {
        debug_assert_eq!(what, "slurm");
        if a.shards == 0 || a.cpus_per_task == 0 {
            return Err(crate::bad_input("--shards/--cpus-per-task: expected at least 1"));
        }
        metaii_sweep::prepare(&spec, &out).map_err(sweep_err)?;
        let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
        let program = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("metaii"));
        let files = metaii_sweep::slurm::emit(&metaii_sweep::slurm::Emit {
            spec: abs(&spec_path),
            out: abs(&out),
            shards: a.shards,
            cpus_per_task: a.cpus_per_task,
            program,
        })
        .map_err(sweep_err)?;
        #[derive(serde::Serialize)]
        struct Emitted {
            files: Vec<PathBuf>,
            shards: usize,
            points: usize,
        }
        let e = Emitted { files, shards: a.shards, points: spec.points() };
        return finish(a.json, &e, &[], || {
            format!("wrote {} ({} points in {} shards); submit with {}", e.files[0].display(), e.points, e.shards, e.files[2].display())
        });
    }
    let shard = Shard::parse(&a.shard).map_err(sweep_err)?;
    let opts = Options { shard, resume: a.resume, threads: a.threads, stop_after_chunks: a.stop_after_chunks, cancel: None };
    let bar = crate::progress::Bar::new(!a.json);
    let r = metaii_sweep::run_shard(&spec, &out, &opts, &bar).map_err(sweep_err)?;
    let warnings: Vec<String> =
        if r.errors > 0 { vec![format!("{} points refused by their experiment (see the `error` column)", r.errors)] } else { vec![] };
    finish(a.json, &r, &warnings, || {
        format!(
            "shard {}/{}: {} points ({} computed, {} resumed) in {:.2} s into {}; merge with `metaii sweep merge {}`",
            r.shard.k,
            r.shard.n,
            r.points,
            r.computed,
            r.resumed,
            r.seconds,
            r.dir.display(),
            out.display()
        )
    })
}
