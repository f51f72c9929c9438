//! Rows, the chunk files (CSV, numbers in Rust's shortest round-trip form, so a chunk reads back the same
//! f64), and the merged table (`sweep.csv` and `sweep.parquet`).

use crate::error::{Error, Result, io};
use crate::run::Manifest;
use crate::spec::Value;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One point's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// The point's index in the spec.
    pub index: usize,
    /// The varying parameters, in the manifest's column order.
    pub params: Vec<Value>,
    /// The metrics, in the manifest's order (`None`: the report has no value).
    pub metrics: Vec<Option<f64>>,
    /// Why the experiment refused or failed at this point.
    pub error: Option<String>,
    /// Seconds the experiments took (a timing column: it differs between runs).
    pub seconds: f64,
}

fn header(m: &Manifest) -> String {
    let mut h = vec!["index".to_string()];
    h.extend(m.columns.iter().cloned());
    h.extend(m.metrics.iter().cloned());
    h.push("error".into());
    h.push("seconds".into());
    h.join(",")
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"").replace(['\n', '\r'], " ")) } else { s.to_string() }
}

fn line(r: &Row) -> String {
    let mut f = vec![r.index.to_string()];
    f.extend(r.params.iter().map(|v| quote(&v.to_string())));
    f.extend(r.metrics.iter().map(|m| m.map(|v| format!("{v:?}")).unwrap_or_default()));
    f.push(r.error.as_deref().map(quote).unwrap_or_default());
    f.push(format!("{:?}", r.seconds));
    f.join(",")
}

/// A chunk file's text: the header and one line per row.
pub fn chunk_text(m: &Manifest, rows: &[Row]) -> String {
    let mut t = header(m);
    t.push('\n');
    for r in rows {
        t.push_str(&line(r));
        t.push('\n');
    }
    t
}

/// Split a CSV line (quotes as written by [`chunk_text`]).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', false) if cur.is_empty() => quoted = true,
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', true) => quoted = false,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Read a chunk file back, checking its header against the manifest.
pub fn read_chunk(path: &Path, m: &Manifest) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    let mut lines = text.lines();
    let bad = |what: String| Error::Input(format!("{}: {what}", path.display()));
    if lines.next() != Some(header(m).as_str()) {
        return Err(bad("its columns are not this sweep's".into()));
    }
    let (np, nm) = (m.columns.len(), m.metrics.len());
    lines
        .enumerate()
        .map(|(i, l)| {
            let f = fields(l);
            if f.len() != np + nm + 3 {
                return Err(bad(format!("line {}: expected {} fields, got {}", i + 2, np + nm + 3, f.len())));
            }
            let num = |s: &str| s.parse::<f64>().map_err(|_| bad(format!("line {}: `{s}` is not a number", i + 2)));
            let params = m
                .columns
                .iter()
                .zip(&f[1..1 + np])
                .map(|(c, s)| if m.text_columns.contains(c) { Ok(Value::Text(s.clone())) } else { num(s).map(Value::Num) })
                .collect::<Result<Vec<_>>>()?;
            let metrics = f[1 + np..1 + np + nm]
                .iter()
                .map(|s| if s.is_empty() { Ok(None) } else { num(s).map(Some) })
                .collect::<Result<Vec<_>>>()?;
            Ok(Row {
                index: f[0].parse().map_err(|_| bad(format!("line {}: bad index `{}`", i + 2, f[0])))?,
                params,
                metrics,
                error: (!f[1 + np + nm].is_empty()).then(|| f[1 + np + nm].clone()),
                seconds: num(&f[2 + np + nm])?,
            })
        })
        .collect()
}

/// The merged table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Table {
    /// The varying parameters' names.
    pub columns: Vec<String>,
    /// The metrics' names.
    pub metrics: Vec<String>,
    /// Every row, by index.
    pub rows: Vec<Row>,
    /// Indices of the spec's points found in no shard.
    pub missing: Vec<usize>,
}

/// Every chunk of every shard folder in `out`, rows by index (a point in two shard layouts appears once; two
/// different results for one point are refused).
pub fn collect(out: &Path) -> Result<(Manifest, Table)> {
    let m = Manifest::read(out)?;
    let mut rows: Vec<Option<Row>> = vec![None; m.points];
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out)
        .map_err(|e| io(out, e))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir() && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("shard-")))
        .collect();
    dirs.sort();
    for d in dirs {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&d)
            .map_err(|e| io(&d, e))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.extension().is_some_and(|x| x == "csv") && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("chunk-"))
            })
            .collect();
        files.sort();
        for f in files {
            for r in read_chunk(&f, &m)? {
                let i = r.index;
                if i >= m.points {
                    return Err(Error::Input(format!("{}: point {i} is beyond the spec's {} points", f.display(), m.points)));
                }
                match &rows[i] {
                    Some(old)
                        if (old.params.clone(), old.metrics.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>())
                            != (r.params.clone(), r.metrics.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>()) =>
                    {
                        return Err(Error::Input(format!("{}: point {i} differs from its result in another shard", f.display())));
                    }
                    Some(_) => {}
                    None => rows[i] = Some(r),
                }
            }
        }
    }
    let missing: Vec<usize> = rows.iter().enumerate().filter(|(_, r)| r.is_none()).map(|(i, _)| i).collect();
    let table = Table { columns: m.columns.clone(), metrics: m.metrics.clone(), rows: rows.into_iter().flatten().collect(), missing };
    Ok((m, table))
}

/// What [`merge`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct MergeReport {
    /// Rows in the table.
    pub rows: usize,
    /// Points of the spec missing from the shards (the table is written only with `allow_missing`).
    pub missing: Vec<usize>,
    /// Rows whose experiment refused or failed.
    pub errors: usize,
    /// `sweep.csv` and `sweep.parquet`.
    pub files: Vec<PathBuf>,
}

/// Merge the shards of `out` into `out/sweep.csv` and `out/sweep.parquet`. Points missing from the shards are
/// an [`Error::Missing`] naming them, unless `allow_missing`.
pub fn merge(out: &Path, allow_missing: bool) -> Result<MergeReport> {
    let (m, t) = collect(out)?;
    if !t.missing.is_empty() && !allow_missing {
        let shown: Vec<String> = t.missing.iter().take(20).map(|i| i.to_string()).collect();
        return Err(Error::Missing(format!(
            "{}: {} of {} points are missing from the shards: {}{} (run or resume their shards, or merge with --allow-missing)",
            out.display(),
            t.missing.len(),
            m.points,
            shown.join(", "),
            if t.missing.len() > 20 { ", ..." } else { "" }
        )));
    }
    let csv = out.join("sweep.csv");
    optics_core::io::write_bytes(&csv, chunk_text(&m, &t.rows).as_bytes())?;
    let pq = out.join("sweep.parquet");
    write_parquet(&pq, &m, &t)?;
    Ok(MergeReport {
        rows: t.rows.len(),
        missing: t.missing,
        errors: t.rows.iter().filter(|r| r.error.is_some()).count(),
        files: vec![csv, pq],
    })
}

/// The table as Parquet (one row group; parameters and metrics as optional doubles, choices and errors as
/// optional UTF-8 strings, `index` as int64), written atomically.
fn write_parquet(path: &Path, m: &Manifest, t: &Table) -> Result<()> {
    use parquet::basic::{ConvertedType, Repetition, Type as Physical};
    use parquet::column::writer::ColumnWriter;
    use parquet::data_type::ByteArray;
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::types::Type;
    let perr = |e: parquet::errors::ParquetError| io(path, e);
    let field = |name: &str, p: Physical, rep: Repetition, utf8: bool| -> Result<Arc<Type>> {
        let b = Type::primitive_type_builder(name, p).with_repetition(rep);
        let b = if utf8 { b.with_converted_type(ConvertedType::UTF8) } else { b };
        Ok(Arc::new(b.build().map_err(perr)?))
    };
    let mut fields = vec![field("index", Physical::INT64, Repetition::REQUIRED, false)?];
    for c in &m.columns {
        let text = m.text_columns.contains(c);
        fields.push(field(c, if text { Physical::BYTE_ARRAY } else { Physical::DOUBLE }, Repetition::OPTIONAL, text)?);
    }
    for c in &m.metrics {
        fields.push(field(c, Physical::DOUBLE, Repetition::OPTIONAL, false)?);
    }
    fields.push(field("error", Physical::BYTE_ARRAY, Repetition::OPTIONAL, true)?);
    fields.push(field("seconds", Physical::DOUBLE, Repetition::REQUIRED, false)?);
    let schema = Arc::new(Type::group_type_builder("sweep").with_fields(fields).build().map_err(perr)?);
    let props = Arc::new(WriterProperties::builder().set_created_by("metaii sweep".into()).build());
    optics_core::io::atomic_write(path, |w| {
        let to_core = |e: parquet::errors::ParquetError| optics_core::Error::Format { path: path.to_path_buf(), reason: e.to_string() };
        let mut writer = SerializedFileWriter::new(w, schema.clone(), props.clone()).map_err(to_core)?;
        let mut rg = writer.next_row_group().map_err(to_core)?;
        let np = m.columns.len();
        let nm = m.metrics.len();
        let mut col = 0usize;
        while let Some(mut cw) = rg.next_column().map_err(to_core)? {
            let doubles = |vals: Vec<Option<f64>>| -> (Vec<f64>, Vec<i16>) {
                (vals.iter().flatten().copied().collect(), vals.iter().map(|v| v.is_some() as i16).collect())
            };
            let strings = |vals: Vec<Option<String>>| -> (Vec<ByteArray>, Vec<i16>) {
                (vals.iter().flatten().map(|s| ByteArray::from(s.as_str())).collect(), vals.iter().map(|v| v.is_some() as i16).collect())
            };
            match cw.untyped() {
                ColumnWriter::Int64ColumnWriter(w) => {
                    let v: Vec<i64> = t.rows.iter().map(|r| r.index as i64).collect();
                    w.write_batch(&v, None, None).map_err(to_core)?;
                }
                ColumnWriter::DoubleColumnWriter(w) => {
                    let vals: Vec<Option<f64>> = if col == np + nm + 2 {
                        t.rows.iter().map(|r| Some(r.seconds)).collect()
                    } else if col <= np {
                        t.rows.iter().map(|r| if let Value::Num(v) = r.params[col - 1] { Some(v) } else { None }).collect()
                    } else {
                        t.rows.iter().map(|r| r.metrics[col - 1 - np]).collect()
                    };
                    let (v, d) = doubles(vals);
                    let defs = (col != np + nm + 2).then_some(d.as_slice());
                    w.write_batch(&v, defs, None).map_err(to_core)?;
                }
                ColumnWriter::ByteArrayColumnWriter(w) => {
                    let vals: Vec<Option<String>> = if col == np + nm + 1 {
                        t.rows.iter().map(|r| r.error.clone()).collect()
                    } else {
                        t.rows.iter().map(|r| if let Value::Text(s) = &r.params[col - 1] { Some(s.clone()) } else { None }).collect()
                    };
                    let (v, d) = strings(vals);
                    w.write_batch(&v, Some(&d), None).map_err(to_core)?;
                }
                _ => unreachable!("the schema has int64, double and byte-array columns only"),
            }
            cw.close().map_err(to_core)?;
            col += 1;
        }
        rg.close().map_err(to_core)?;
        writer.close().map_err(to_core)?;
        Ok(())
    })?;
    Ok(())
}
