//! `metaii sweep`: a SIGKILLed shard resumed, the Slurm array run with Slurm's variables, bad input refused.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn metaii() -> Command {
    Command::new(env!("CARGO_BIN_EXE_metaii"))
}

const SPEC: &str = r#"
experiment = "rcwa"
metrics = ["t00_power", "phase_rad"]
chunk = 4
[base]
harmonics = 49
[[axis]]
name = "height"
values = ["400nm", "500nm", "600nm", "700nm"]
[[axis]]
name = "width"
range = { from = "0nm", to = "380nm", count = 30 }
"#;

fn write_spec(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("spec.toml");
    std::fs::write(&p, SPEC).unwrap();
    p
}

fn ok(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// The merged CSV without the timing column.
fn table(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("sweep.csv")).unwrap().lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

fn chunks(dir: &Path) -> usize {
    std::fs::read_dir(dir).map(|d| d.flatten().filter(|e| e.file_name().to_string_lossy().ends_with(".csv")).count()).unwrap_or(0)
}

#[test]
fn a_killed_shard_resumes_to_the_table_of_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path());
    let whole = tmp.path().join("whole");
    ok(metaii().arg("sweep").arg(&spec).arg("--out").arg(&whole).args(["--threads", "1", "--json"]));
    ok(metaii().args(["sweep", "merge"]).arg(&whole));

    let killed = tmp.path().join("killed");
    let mut child = metaii()
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&killed)
        .args(["--threads", "1", "--json"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let shard = killed.join("shard-0-of-1");
    let t0 = Instant::now();
    while chunks(&shard) < 3 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = chunks(&shard);
    assert!((3..30).contains(&done), "the kill must land mid-sweep (30 chunks), found {done}");
    ok(metaii().arg("sweep").arg(&spec).arg("--out").arg(&killed).args(["--threads", "1", "--resume"]));
    ok(metaii().args(["sweep", "merge"]).arg(&killed));
    assert_eq!(table(&killed), table(&whole));
    assert!(std::fs::read_dir(&shard).unwrap().flatten().all(|e| !e.file_name().to_string_lossy().ends_with(".tmp")));
}

#[test]
fn the_emitted_slurm_array_run_task_by_task_then_merged_equals_one_shard() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path());
    let one = tmp.path().join("one");
    ok(metaii().arg("sweep").arg(&spec).arg("--out").arg(&one));
    ok(metaii().args(["sweep", "merge"]).arg(&one));
    let arr = tmp.path().join("array");
    ok(metaii().arg("sweep").arg(&spec).arg("--out").arg(&arr).args(["--emit", "slurm", "--shards", "3", "--cpus-per-task", "2"]));
    let sbatch = std::fs::read_to_string(arr.join("slurm/sweep.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --array=0-2") && sbatch.contains("#SBATCH --cpus-per-task=2"), "{sbatch}");
    assert!(sbatch.contains("SLURM_ARRAY_TASK_ID") && sbatch.contains("SLURM_CPUS_PER_TASK"));
    let submit = std::fs::read_to_string(arr.join("slurm/submit.sh")).unwrap();
    assert!(submit.contains("--dependency=afterok:") && submit.contains("merge.sbatch"));
    // The tasks as Slurm would start them (in any order), then the merge job.
    for k in [2, 0, 1] {
        let o = Command::new("bash")
            .arg(arr.join("slurm/sweep.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_CPUS_PER_TASK", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "task {k}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let o = Command::new("bash").arg(arr.join("slurm/merge.sbatch")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(table(&arr), table(&one));
    assert!(arr.join("sweep.parquet").exists() && arr.join("logs/shard-1-of-3.log").exists());
}

#[test]
fn bad_specs_and_shards_exit_2_in_one_line_without_output() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path());
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[[axis]]\nname = \"colour\"\nvalues = [1]\n").unwrap();
    let out = tmp.path().join("never");
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (vec!["sweep".into(), bad.clone().into(), "--out".into(), out.clone().into()], "unknown parameter `colour`"),
        (
            vec!["sweep".into(), spec.clone().into(), "--out".into(), out.clone().into(), "--shard".into(), "3/3".into()],
            "--shard: expected k/n with 0 <= k < n",
        ),
        (vec!["sweep".into(), "no/such.toml".into(), "--out".into(), out.clone().into()], "no/such.toml"),
        (vec!["sweep".into(), "merge".into(), out.clone().into()], "not a sweep folder"),
    ];
    for (args, want) in cases {
        let o = metaii().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want) && err.trim_end().lines().count() == 1, "{args:?}: {err}");
    }
    assert!(!out.exists(), "a refused sweep wrote {}", out.display());
}
