//! Running one shard: its points, in chunks written atomically, resumable after a kill.

use crate::error::{Error, Result, io};
use crate::spec::Spec;
use crate::table::{Row, chunk_text, read_chunk};
use metaii_api::{Context, Progress};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Shard `k` of `n`: the points `k, k + n, k + 2n, ...`, so every shard gets a share of each part of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `0 <= k < n`.
    pub k: usize,
    /// Shards in all.
    pub n: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    pub const ALL: Shard = Shard { k: 0, n: 1 };

    /// Parse `k/n`.
    pub fn parse(s: &str) -> Result<Shard> {
        let bad = || Error::Input(format!("--shard: expected k/n with 0 <= k < n, got `{s}`"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n) = (k.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        Shard::new(k, n).map_err(|_| bad())
    }

    /// Shard `k` of `n`, checked.
    pub fn new(k: usize, n: usize) -> Result<Shard> {
        if n == 0 || k >= n {
            return Err(Error::Input(format!("--shard: expected k/n with 0 <= k < n, got {k}/{n}")));
        }
        Ok(Shard { k, n })
    }

    /// The shard's point indices, in order.
    pub fn indices(&self, points: usize) -> Vec<usize> {
        (self.k..points).step_by(self.n).collect()
    }

    /// The shard's folder name.
    pub fn dir_name(&self) -> String {
        format!("shard-{}-of-{}", self.k, self.n)
    }
}

/// What a sweep folder records about its spec (`sweep.json`): resuming or merging checks it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`Spec::hash`].
    pub spec_hash: String,
    /// Points of the spec.
    pub points: usize,
    /// The varying parameters' columns.
    pub columns: Vec<String>,
    /// Which of them are text (choices).
    pub text_columns: Vec<String>,
    /// The metrics' columns.
    pub metrics: Vec<String>,
    /// The spec, parsed and expanded.
    pub spec: serde_json::Value,
}

impl Manifest {
    /// The manifest of a spec.
    pub fn of(spec: &Spec) -> Manifest {
        let columns = spec.columns();
        let text_columns = columns.iter().filter(|c| matches!(spec.kind(c), Some(crate::experiment::Kind::Text(_)))).cloned().collect();
        Manifest {
            spec_hash: spec.hash(),
            points: spec.points(),
            columns,
            text_columns,
            metrics: spec.metrics.clone(),
            spec: serde_json::to_value(spec).expect("a spec serialises"),
        }
    }

    /// Read `DIR/sweep.json`.
    pub fn read(dir: &Path) -> Result<Manifest> {
        let p = dir.join("sweep.json");
        let text = std::fs::read_to_string(&p).map_err(|e| Error::Input(format!("{}: not a sweep folder ({e})", dir.display())))?;
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", p.display())))
    }
}

/// How to run a shard.
#[derive(Clone, Debug)]
pub struct Options {
    /// Which shard.
    pub shard: Shard,
    /// Continue a shard that has chunks already (otherwise such a shard is refused).
    pub resume: bool,
    /// Worker threads for the shard's points (each point runs on one thread); 0 is the current rayon pool.
    pub threads: usize,
    /// A test hook: stop (with an error) after writing this many chunks, as a kill would.
    pub stop_after_chunks: Option<usize>,
    /// Set from another thread to stop before the next chunk (an interrupted Python call sets it).
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for Options {
    fn default() -> Self {
        Options { shard: Shard::ALL, resume: false, threads: 0, stop_after_chunks: None, cancel: None }
    }
}

/// What a shard run did.
#[derive(Clone, Debug, Serialize)]
pub struct ShardReport {
    /// The shard.
    pub shard: Shard,
    /// Its points.
    pub points: usize,
    /// Points computed by this run.
    pub computed: usize,
    /// Points found done in chunks of an earlier run.
    pub resumed: usize,
    /// Points whose experiment refused or failed (their `error` column says why).
    pub errors: usize,
    /// Chunks written by this run.
    pub chunks_written: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Mean seconds per computed point spent outside the experiments (planning, requests, metrics, writing).
    pub overhead_per_point_s: f64,
    /// The shard's folder.
    pub dir: PathBuf,
}

fn chunk_path(dir: &Path, c: usize) -> PathBuf {
    dir.join(format!("chunk-{c:06}.csv"))
}

/// Write the manifest, or check the one there against the spec.
pub fn prepare(spec: &Spec, out: &Path) -> Result<Manifest> {
    // A system that does not load would turn every point into an error row: refuse it before any work.
    if let Some(s) = &spec.system {
        metaii_api::input::load_system(Some(s), "paper-real").map_err(|e| Error::Spec(format!("system: {e}")))?;
    }
    let manifest = Manifest::of(spec);
    let path = out.join("sweep.json");
    if path.exists() {
        let old = Manifest::read(out)?;
        if old.spec_hash != manifest.spec_hash {
            return Err(Error::Input(format!(
                "{}: holds a sweep of another spec (hash {}, this spec {}); choose another --out",
                out.display(),
                old.spec_hash,
                manifest.spec_hash
            )));
        }
        return Ok(old);
    }
    std::fs::create_dir_all(out).map_err(|e| Error::Input(format!("--out {}: cannot create the directory: {e}", out.display())))?;
    let text = serde_json::to_string_pretty(&manifest).expect("a manifest serialises") + "\n";
    optics_core::io::write_bytes(&path, text.as_bytes())?;
    Ok(manifest)
}

/// Run shard `opts.shard` of `spec` into `out`: chunks of `spec.chunk` points, each written atomically as
/// `out/shard-K-of-N/chunk-C.csv`, a log line per chunk in `out/logs/shard-K-of-N.log`, progress to `progress`.
/// With `opts.resume`, the chunks already there are kept and the rest computed; a point's result does not
/// depend on the shard, the thread count or the order.
pub fn run_shard(spec: &Spec, out: &Path, opts: &Options, progress: &dyn Progress) -> Result<ShardReport> {
    let t0 = Instant::now();
    let manifest = prepare(spec, out)?;
    let dir = out.join(opts.shard.dir_name());
    std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
    let indices = opts.shard.indices(spec.points());
    let chunks: Vec<&[usize]> = indices.chunks(spec.chunk).collect();
    let done: Vec<bool> = (0..chunks.len()).map(|c| chunk_path(&dir, c).exists()).collect();
    let have = done.iter().filter(|d| **d).count();
    if have > 0 && !opts.resume {
        return Err(Error::Input(format!("{}: holds {have} chunks of an earlier run; pass --resume to continue it", dir.display())));
    }
    // A kill between a temporary file's creation and its rename leaves it behind, holding no chunk: the
    // missing chunk is written again below, and that atomic write removes its dead writer's temporary.
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| io(&logs, e))?;
    let log_path = logs.join(format!("{}.log", opts.shard.dir_name()));
    let mut log = std::fs::OpenOptions::new().create(true).append(true).open(&log_path).map_err(|e| io(&log_path, e))?;
    let mut resumed = 0;
    for (c, chunk) in chunks.iter().enumerate().filter(|(c, _)| done[*c]) {
        // A resumed chunk must be this spec's: its rows are read back and checked.
        let rows = read_chunk(&chunk_path(&dir, c), &manifest)?;
        if rows.iter().map(|r| r.index).ne(chunk.iter().copied()) {
            return Err(Error::Input(format!("{}: holds other points than this shard's chunk {c}", chunk_path(&dir, c).display())));
        }
        resumed += chunk.len();
    }
    let _ = writeln!(
        log,
        "shard {}/{}: {} points in {} chunks, {resumed} points done before",
        opts.shard.k,
        opts.shard.n,
        indices.len(),
        chunks.len()
    );
    progress.begin(&format!("sweep shard {}/{}", opts.shard.k, opts.shard.n), indices.len() as u64);
    progress.advance(resumed as u64);
    let pool = match opts.threads {
        0 => None,
        t => Some(rayon::ThreadPoolBuilder::new().num_threads(t).build().map_err(|e| Error::Io(format!("thread pool: {e}")))?),
    };
    let (mut computed, mut errors, mut written, mut experiment_s) = (0, 0, 0, 0.0);
    let run_start = Instant::now();
    for (c, chunk) in chunks.iter().enumerate().filter(|(c, _)| !done[*c]) {
        if opts.cancel.as_ref().is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
            let _ = writeln!(log, "cancelled after {written} chunks");
            return Err(Error::Io(format!("cancelled after {written} chunks (resume with --resume)")));
        }
        if opts.stop_after_chunks.is_some_and(|s| written >= s) {
            let _ = writeln!(log, "stopped after {written} chunks (test hook)");
            return Err(Error::Io(format!("stopped after {written} chunks (test hook)")));
        }
        let tc = Instant::now();
        let eval = || -> Vec<Row> {
            use rayon::prelude::*;
            chunk.par_iter().map(|&i| crate::evaluate(spec, i, &Context::sequential())).collect()
        };
        let rows = match &pool {
            Some(p) => p.install(eval),
            None => eval(),
        };
        errors += rows.iter().filter(|r| r.error.is_some()).count();
        experiment_s += rows.iter().map(|r| r.seconds).sum::<f64>();
        let path = chunk_path(&dir, c);
        optics_core::io::write_bytes(&path, chunk_text(&manifest, &rows).as_bytes())?;
        computed += chunk.len();
        written += 1;
        progress.advance(chunk.len() as u64);
        let elapsed = run_start.elapsed().as_secs_f64();
        let left = indices.len() - resumed - computed;
        let eta = elapsed / computed as f64 * left as f64;
        let _ = writeln!(
            log,
            "chunk {c}: {} points in {:.3} s; {}/{} done; ETA {eta:.1} s",
            chunk.len(),
            tc.elapsed().as_secs_f64(),
            resumed + computed,
            indices.len()
        );
    }
    progress.end();
    let seconds = t0.elapsed().as_secs_f64();
    let threads = pool.as_ref().map_or(rayon::current_num_threads(), |p| p.current_num_threads()) as f64;
    // The experiments ran `experiment_s` thread-seconds; what the wall clock spent beyond them per point.
    let overhead =
        if computed > 0 { ((run_start.elapsed().as_secs_f64() - experiment_s / threads) / computed as f64).max(0.0) } else { 0.0 };
    let _ = writeln!(log, "done: {computed} computed, {resumed} resumed, {errors} errors, {seconds:.3} s");
    Ok(ShardReport {
        shard: opts.shard,
        points: indices.len(),
        computed,
        resumed,
        errors,
        chunks_written: written,
        seconds,
        overhead_per_point_s: overhead,
        dir,
    })
}
