//! Shards, resume, merge and the spec's refusals.

use metaii_api::Silent;
use metaii_sweep::{Error, Options, Shard, Spec, Table, collect, merge, run_shard};
use std::path::Path;

const CELLS: &str = r#"
experiment = "rcwa"
metrics = ["t00_power", "phase_rad", "t_total"]
chunk = 3
[base]
harmonics = 9
[[axis]]
name = "shape"
values = ["square", "circle"]
[[axis]]
name = "width"
range = { from = "0nm", to = "380nm", count = 7 }
[random]
count = 2
seed = 5
[[random.draw]]
name = "height"
normal = { mean = "600nm", sd = "20nm" }
"#;

fn spec(text: &str) -> Spec {
    Spec::parse(text, "test.toml").unwrap()
}

/// A row without its timing: index, parameters, metric bits, error.
type Untimed = (usize, Vec<String>, Vec<Option<u64>>, Option<String>);

/// The table without its timing column.
fn untimed(t: &Table) -> Vec<Untimed> {
    t.rows
        .iter()
        .map(|r| {
            (
                r.index,
                r.params.iter().map(|v| v.to_string()).collect(),
                r.metrics.iter().map(|m| m.map(f64::to_bits)).collect(),
                r.error.clone(),
            )
        })
        .collect()
}

fn run_all(s: &Spec, out: &Path, n: usize, threads: usize) -> Table {
    for k in 0..n {
        run_shard(s, out, &Options { shard: Shard::new(k, n).unwrap(), threads, ..Options::default() }, &Silent).unwrap();
    }
    let r = merge(out, false).unwrap();
    assert_eq!(r.rows, s.points());
    collect(out).unwrap().1
}

#[test]
fn one_shard_and_three_shards_give_the_same_table_at_any_thread_count() {
    let s = spec(CELLS);
    assert_eq!(s.points(), 2 * 7 * 2);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let one = run_all(&s, a.path(), 1, 2);
    let three = run_all(&s, b.path(), 3, 1);
    assert_eq!(untimed(&one), untimed(&three));
    assert!(one.missing.is_empty() && one.rows.iter().all(|r| r.error.is_none()));
    // The draws are the spec's: a normal around 600 nm, the same for both shapes and widths of a sample.
    let h: Vec<f64> = one.rows.iter().map(|r| if let metaii_sweep::Value::Num(v) = r.params[3] { v } else { f64::NAN }).collect();
    assert!(h.iter().all(|v| (v - 600e-9).abs() < 100e-9) && h[0] != h[1] && h[0] == h[2], "{h:?}");
    // The merged CSV reads back bit for bit (shortest round-trip numbers).
    let csv = std::fs::read_to_string(a.path().join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + s.points());
    for (line, row) in csv.lines().skip(1).zip(&one.rows) {
        let f: Vec<&str> = line.split(',').collect();
        let metrics: Vec<u64> = f[5..8].iter().map(|v| v.parse::<f64>().unwrap().to_bits()).collect();
        assert_eq!(metrics, row.metrics.iter().map(|m| m.unwrap().to_bits()).collect::<Vec<_>>(), "{line}");
    }
    assert!(a.path().join("sweep.parquet").metadata().unwrap().len() > 500);
}

#[test]
fn a_stopped_shard_resumes_to_the_uninterrupted_table() {
    let s = spec(CELLS);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let whole = run_all(&s, a.path(), 1, 1);
    let stop = Options { stop_after_chunks: Some(2), ..Options::default() };
    assert!(run_shard(&s, b.path(), &stop, &Silent).is_err());
    // Not resumed: refused, since chunks are there.
    let e = run_shard(&s, b.path(), &Options::default(), &Silent).unwrap_err();
    assert!(e.to_string().contains("holds 2 chunks of an earlier run; pass --resume"), "{e}");
    // Merging now names the missing points.
    let e = merge(b.path(), false).unwrap_err();
    assert!(matches!(e, Error::Missing(_)) && e.to_string().contains("22 of 28 points are missing"), "{e}");
    let r = run_shard(&s, b.path(), &Options { resume: true, ..Options::default() }, &Silent).unwrap();
    assert_eq!((r.resumed, r.computed), (6, 22));
    merge(b.path(), false).unwrap();
    assert_eq!(untimed(&collect(b.path()).unwrap().1), untimed(&whole));
}

#[test]
fn resuming_into_another_specs_folder_is_refused() {
    let out = tempfile::tempdir().unwrap();
    run_shard(&spec(CELLS), out.path(), &Options::default(), &Silent).unwrap();
    let other = spec(&CELLS.replace("count = 7", "count = 8"));
    let e = run_shard(&other, out.path(), &Options { resume: true, ..Options::default() }, &Silent).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("holds a sweep of another spec"), "{e}");
}

#[test]
fn a_point_the_experiment_refuses_is_a_row_with_its_error() {
    let s = spec(
        "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[base]\nharmonics = 9\n[[axis]]\nname = \"width\"\nvalues = [\"100nm\", \"500nm\"]\n",
    );
    let out = tempfile::tempdir().unwrap();
    let t = run_all(&s, out.path(), 1, 1);
    assert!(t.rows[0].error.is_none() && t.rows[0].metrics[0].is_some());
    assert!(
        t.rows[1].error.as_deref().unwrap().starts_with("rcwa: --width: expected a width between 0 and the period"),
        "{:?}",
        t.rows[1].error
    );
    assert_eq!(t.rows[1].metrics, vec![None]);
}

#[test]
fn malformed_specs_are_refused_in_one_line_naming_the_field() {
    let cases: &[(&str, &str)] = &[
        ("experiment = \"rcwa\"\nmetrics = [", "test.toml: "),
        ("experiment = \"fdtd\"\nmetrics = [\"t00_power\"]", "experiment: expected `rcwa`, `fig2` or `focus-cue`, got `fdtd`"),
        (
            "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[[axis]]\nname = \"radius\"\nvalues = [1]",
            "axis `radius`: unknown parameter `radius` (parameters of rcwa: period, height",
        ),
        (
            "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[[axis]]\nname = \"width\"\nrange = { from = \"300nm\", to = \"100nm\", count = 4 }",
            "axis `width`: expected to > from, got from 0.0000003 to 0.0000001 (an empty range)",
        ),
        (
            "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[[axis]]\nname = \"width\"\nvalues = []",
            "axis `width`: expected at least one value",
        ),
        ("experiment = \"rcwa\"\nmetrics = [\"strehl\"]", "metrics: unknown metric `strehl` (metrics of rcwa: t00_re"),
        (
            "experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\n[[axis]]\nname = \"width\"\nvalues = [\"200 parsecs\"]",
            "axis `width` values: ",
        ),
        ("experiment = \"rcwa\"\nmetrics = [\"t00_power\"]\ncolour = 1", "spec: unknown key `colour`"),
        (
            "experiment = \"fig2\"\nmetrics = [\"strehl\"]\n[random]\ncount = 4\n[[random.draw]]\nname = \"seed\"\nuniform = { low = 3, high = 3 }",
            "draw `seed`: expected high > low",
        ),
    ];
    for (text, want) in cases {
        let e = Spec::parse(text, "test.toml").unwrap_err();
        let m = e.to_string();
        assert!(e.is_input() && m.starts_with("test.toml: ") && m.contains(want) && !m.contains('\n'), "{m}\nwanted: {want}");
    }
    for bad in ["3/3", "1/0", "a/b", "2"] {
        let e = Shard::parse(bad).unwrap_err();
        assert!(e.to_string().starts_with("--shard: expected k/n with 0 <= k < n"), "{e}");
    }
}

#[test]
fn the_coverage_study_groups_widths_per_height_period_and_wavelength() {
    let s = spec(
        r#"
experiment = "rcwa"
metrics = ["phase_rad", "t00_power"]
[base]
harmonics = 9
[[axis]]
name = "height"
values = ["400nm", "800nm"]
[[axis]]
name = "period"
values = ["350nm", "416nm"]
[[axis]]
name = "fill"
range = { from = 0.0, to = 0.9, count = 10 }
[[axis]]
name = "wavelength"
values = ["547nm"]
"#,
    );
    let out = tempfile::tempdir().unwrap();
    run_all(&s, out.path(), 2, 1);
    let r = metaii_sweep::studies::phase_coverage(out.path(), &out.path().join("study")).unwrap();
    assert_eq!(r.cells.len(), 4);
    // Taller pillars delay more: coverage grows with height at each period.
    for p in [350e-9, 416e-9] {
        let at = |h: f64| r.cells.iter().find(|c| (c.height_m - h).abs() < 1e-15 && (c.period_m - p).abs() < 1e-15).unwrap().coverage_2pi;
        assert!(at(800e-9) > at(400e-9) && at(400e-9) > 0.1, "{} {}", at(400e-9), at(800e-9));
    }
    assert!(r.files.iter().any(|f| f.ends_with("coverage.png")) && r.files.iter().all(|f| f.exists()));
    // `fill` is the width over the period: the widest point at 416 nm is 0.9 x 416 nm, as `rcwa` solves it.
    let t = collect(out.path()).unwrap().1;
    let last = t.rows.iter().rev().find(|r| r.params[1] == metaii_sweep::Value::Num(416e-9)).unwrap();
    let metaii_sweep::Value::Num(fill) = last.params[2] else { panic!("fill is a number") };
    assert!((fill - 0.9).abs() < 1e-15);
    let one = metaii_api::rcwa::run(
        &metaii_api::rcwa::Request { width: fill * 416e-9, height: 800e-9, period: 416e-9, harmonics: 9, ..Default::default() },
        &metaii_api::Context::sequential(),
    )
    .unwrap();
    assert_eq!(last.metrics[0], Some(one.phase_rad));
}
