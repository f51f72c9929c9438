//! Design-space and tolerance sweeps over the metaii experiments, sharded and resumable.
//!
//! A sweep spec (TOML, docs/sweeps.md) names the experiments (`rcwa`, `fig2`, `focus-cue`), the fixed
//! parameters (`[base]`), the grid axes (`[[axis]]`: values or a range), seeded random draws (`[random]`,
//! normal or uniform, crossed with the grid) and the metrics kept. Its points are numbered; point `i`'s
//! parameters are a function of `i` alone ([`Spec::point`]), shard `k/n` takes the points `k, k + n, ...`
//! ([`Shard`]), and each point runs on one thread through the library API, so a point's result does not depend
//! on the shard, the thread count or the order. Results go to chunk files written atomically; a killed shard
//! resumes at its first missing chunk ([`run_shard`]). [`merge`] joins the shards into one table, Parquet and
//! CSV, naming any point no shard holds. [`slurm::emit`] writes a Slurm array for the shards and a merge job.
//!
//! ```
//! use metaii_sweep::{Spec, Options, run_shard, merge};
//! let spec = Spec::parse(r#"
//!     experiment = "rcwa"
//!     metrics = ["t00_power", "phase_rad"]
//!     [base]
//!     harmonics = 9
//!     [[axis]]
//!     name = "width"
//!     range = { from = "0nm", to = "300nm", count = 4 }
//! "#, "inline.toml").unwrap();
//! let out = tempfile::tempdir().unwrap();
//! let shard = run_shard(&spec, out.path(), &Options::default(), &metaii_api::Silent).unwrap();
//! assert_eq!(shard.computed, 4);
//! let merged = merge(out.path(), false).unwrap();
//! assert_eq!((merged.rows, merged.missing.len()), (4, 0));
//! ```

pub mod error;
pub mod experiment;
pub mod run;
pub mod slurm;
pub mod spec;
pub mod studies;
pub mod table;

pub use error::{Error, Result};
pub use experiment::Experiment;
pub use run::{Manifest, Options, Shard, ShardReport, prepare, run_shard};
pub use spec::{Spec, Value};
pub use table::{MergeReport, Row, Table, collect, merge};

use metaii_api::Context;
use std::time::Instant;

/// Evaluate point `index` of `spec`: every experiment at its parameters, the metrics in the spec's order. An
/// experiment that refuses the point (a width beyond the period, say) or fails gives a row with its `error`.
pub fn evaluate(spec: &Spec, index: usize, ctx: &Context) -> Row {
    let t = Instant::now();
    let point = spec.point(index);
    let params = spec.parameters_of(&point);
    let mut values: Vec<Option<f64>> = vec![None; spec.metrics.len()];
    let mut error = None;
    for e in &spec.experiments {
        match e.run(spec.system.as_deref(), &params, &spec.metrics, ctx) {
            Ok(got) => {
                for (name, v) in got {
                    if let Some(i) = spec.metrics.iter().position(|m| *m == name) {
                        values[i] = v;
                    }
                }
            }
            Err(err) => {
                error = Some(format!("{}: {err}", e.name()));
                break;
            }
        }
    }
    Row { index, params: point.into_iter().map(|(_, v)| v).collect(), metrics: values, error, seconds: t.elapsed().as_secs_f64() }
}
