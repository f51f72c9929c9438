//! Slurm job-array scripts for a sweep: one array task per shard, and a merge job that depends on the array.

use crate::error::{Result, io};
use std::path::{Path, PathBuf};

/// What to emit.
#[derive(Clone, Debug)]
pub struct Emit {
    /// The spec file (absolute paths are best: tasks run wherever Slurm starts them).
    pub spec: PathBuf,
    /// The sweep folder.
    pub out: PathBuf,
    /// Shards, one array task each.
    pub shards: usize,
    /// CPUs per task (`--cpus-per-task`; the task reads the count back from `SLURM_CPUS_PER_TASK`).
    pub cpus_per_task: usize,
    /// The `metaii` program the tasks run.
    pub program: PathBuf,
}

fn sh(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

/// Write `out/slurm/sweep.sbatch` (the array), `out/slurm/merge.sbatch` (the merge) and
/// `out/slurm/submit.sh` (submits the array, then the merge with `--dependency=afterok:` on it).
pub fn emit(e: &Emit) -> Result<Vec<PathBuf>> {
    let dir = e.out.join("slurm");
    std::fs::create_dir_all(&dir).map_err(|err| io(&dir, err))?;
    let logs = e.out.join("logs");
    std::fs::create_dir_all(&logs).map_err(|err| io(&logs, err))?;
    let (prog, spec, out) = (sh(&e.program), sh(&e.spec), sh(&e.out));
    let n = e.shards;
    let array = format!(
        "#!/bin/bash
# metaii sweep: one array task per shard ({n} shards). Submit with submit.sh (the merge runs after the array).
#SBATCH --job-name=metaii-sweep
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --output={logs}/slurm-%A_%a.out
set -euo pipefail
: \"${{SLURM_ARRAY_TASK_ID:?run as a Slurm array task (or set SLURM_ARRAY_TASK_ID)}}\"
threads=\"${{SLURM_CPUS_PER_TASK:-1}}\"
# --resume: a task that was preempted or requeued continues from its last complete chunk.
exec {prog} sweep {spec} --out {out} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --threads \"$threads\" --resume
",
        last = n - 1,
        cpus = e.cpus_per_task,
        logs = e.out.join("logs").display(),
    );
    let merge = format!(
        "#!/bin/bash
# metaii sweep: merge the shards into sweep.parquet and sweep.csv (after the array, see submit.sh).
#SBATCH --job-name=metaii-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --output={logs}/slurm-merge-%j.out
set -euo pipefail
exec {prog} sweep merge {out}
",
        logs = e.out.join("logs").display(),
    );
    let submit = "#!/bin/bash
# Submit the shard array, then the merge, which starts only when every array task has succeeded.
set -euo pipefail
cd \"$(dirname \"$0\")\"
array=$(sbatch --parsable sweep.sbatch)
sbatch --dependency=afterok:\"${array%%;*}\" merge.sbatch
"
    .to_string();
    let mut files = Vec::new();
    for (name, text) in [("sweep.sbatch", array), ("merge.sbatch", merge), ("submit.sh", submit)] {
        let p = dir.join(name);
        optics_core::io::write_bytes(&p, text.as_bytes())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755));
        }
        files.push(p);
    }
    Ok(files)
}
