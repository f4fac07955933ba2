//! `summary.parquet` beside `summary.csv`: the same columns, typed, for pandas/pyarrow and
//! polars (`pd.read_parquet`, `pl.read_parquet`).
//!
//! Written from the finished `summary.csv` (the one source of the rows), through
//! `.partial`, fsync'd and renamed. Types by column: `point` INT64; `period`, `attractors`
//! INT32; `status`, `class`, `direction` UTF8 strings; the `--floquet` multipliers
//! `multiplier_K_re/im` FLOAT; every other column DOUBLE. Every
//! column is OPTIONAL: an empty CSV field (an exponent a diverged point lacks) is a null.
//! The `parquet` crate (Apache Arrow's Rust implementation), its low-level column writer,
//! zstd-compressed pages (pyarrow, polars and DuckDB read them): a `--floquet` map's 20 more
//! columns took `results/map-omega-k`'s uncompressed all-DOUBLE file from 8.2 to 16.9 MB.
//!
//! `rotorsweep export DIR --hits parquet` writes `hits.parquet` the same way ([`HitsWriter`]):
//! one row per section hit, for `pd.read_parquet` / `pl.read_parquet` with no MCAP reader.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, FloatType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;

/// Every file's writer settings: zstd at its default level, and the floating-point columns
/// byte-stream-split (their bytes grouped by significance, which zstd compresses far better
/// than whole values; pyarrow, polars and DuckDB decode it) without a dictionary.
fn properties_for(float_columns: &[&str]) -> Arc<WriterProperties> {
    use parquet::basic::{Compression, Encoding, ZstdLevel};
    use parquet::schema::types::ColumnPath;
    let mut b =
        WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::default()));
    for c in float_columns {
        let path = ColumnPath::from(*c);
        b = b
            .set_column_dictionary_enabled(path.clone(), false)
            .set_column_encoding(path, Encoding::BYTE_STREAM_SPLIT);
    }
    Arc::new(b.build())
}

/// A column's Parquet type.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Int64,
    Int32,
    Text,
    Double,
    Float,
}

fn kind(name: &str) -> Kind {
    match name {
        "point" => Kind::Int64,
        "period" | "attractors" | "families" => Kind::Int32,
        "status" | "class" | "direction" | "rub" => Kind::Text,
        // The 8 multipliers of `--floquet`: 7 digits are more than the monodromy of a
        // settled run holds (a GPU run's are good to about 1e-6), at half the bytes.
        n if n.starts_with("multiplier_") => Kind::Float,
        _ => Kind::Double,
    }
}

/// The Parquet file beside a CSV table (`summary.csv` -> `summary.parquet`).
pub fn parquet_path(csv: &Path) -> PathBuf {
    csv.with_extension("parquet")
}

/// Write `summary.parquet` beside `csv`.
pub fn write_beside(csv: &Path) -> anyhow::Result<PathBuf> {
    let super::csv::Columns { names, cols } = super::csv::Columns::read(csv)?;
    let fields: Vec<String> = names
        .iter()
        .map(|n| {
            let t = match kind(n) {
                Kind::Int64 => "INT64",
                Kind::Int32 => "INT32",
                Kind::Text => "BYTE_ARRAY",
                Kind::Double => "DOUBLE",
                Kind::Float => "FLOAT",
            };
            let ann = if kind(n) == Kind::Text { " (UTF8)" } else { "" };
            format!("OPTIONAL {t} {n}{ann};")
        })
        .collect();
    let schema = Arc::new(parse_message_type(&format!(
        "message summary {{ {} }}",
        fields.join(" ")
    ))?);
    let out = parquet_path(csv);
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    let file = crate::outputs::create_fresh(&partial)?;
    let floats: Vec<&str> = names
        .iter()
        .map(String::as_str)
        .filter(|n| matches!(kind(n), Kind::Double | Kind::Float))
        .collect();
    let mut w = SerializedFileWriter::new(file, schema, properties_for(&floats))?;
    let mut rg = w.next_row_group()?;
    let mut i = 0;
    while let Some(mut col) = rg.next_column()? {
        let (name, values) = (&names[i], &cols[i]);
        let def: Vec<i16> = values.iter().map(|v| (!v.is_empty()) as i16).collect();
        let present = values.iter().filter(|v| !v.is_empty());
        let bad =
            |v: &str| anyhow::anyhow!("{}: column {name}: '{v}' is not a number", csv.display());
        match kind(name) {
            Kind::Int64 => {
                let x = present
                    .map(|v| v.parse::<i64>().map_err(|_| bad(v)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                col.typed::<Int64Type>().write_batch(&x, Some(&def), None)?;
            }
            Kind::Int32 => {
                let x = present
                    .map(|v| v.parse::<i32>().map_err(|_| bad(v)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                col.typed::<Int32Type>().write_batch(&x, Some(&def), None)?;
            }
            Kind::Double => {
                let x = present
                    .map(|v| v.parse::<f64>().map_err(|_| bad(v)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                col.typed::<DoubleType>()
                    .write_batch(&x, Some(&def), None)?;
            }
            Kind::Float => {
                let x = present
                    .map(|v| v.parse::<f32>().map_err(|_| bad(v)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                col.typed::<FloatType>().write_batch(&x, Some(&def), None)?;
            }
            Kind::Text => {
                let x: Vec<ByteArray> = present.map(|v| ByteArray::from(v.as_str())).collect();
                col.typed::<ByteArrayType>()
                    .write_batch(&x, Some(&def), None)?;
            }
        }
        col.close()?;
        i += 1;
    }
    rg.close()?;
    let file = w.into_inner()?;
    file.sync_all()?;
    drop(file);
    std::fs::rename(&partial, &out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;

    #[test]
    fn parquet_has_the_csv_rows_typed_with_nulls() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("summary.csv");
        std::fs::write(
            &csv,
            "point,omega,period,status,lyapunov\n0,0.75,1,periodic,-0.01\n1,0.8,0,diverged,\n",
        )
        .unwrap();
        let p = write_beside(&csv).unwrap();
        let r = SerializedFileReader::new(std::fs::File::open(&p).unwrap()).unwrap();
        let rows: Vec<Vec<(String, Field)>> = r
            .get_row_iter(None)
            .unwrap()
            .map(|row| {
                row.unwrap()
                    .get_column_iter()
                    .map(|(n, f)| (n.clone(), f.clone()))
                    .collect()
            })
            .collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0][0], ("point".into(), Field::Long(0)));
        assert_eq!(rows[0][1], ("omega".into(), Field::Double(0.75)));
        assert_eq!(rows[0][2], ("period".into(), Field::Int(1)));
        assert_eq!(rows[1][3], ("status".into(), Field::Str("diverged".into())));
        assert_eq!(rows[1][4], ("lyapunov".into(), Field::Null));
        assert!(!dir.path().join("summary.parquet.partial").exists());
    }
}

/// Rows of a hits table buffered before a row group is written.
const HIT_ROW_GROUP: usize = 1 << 20;

/// Columns of `hits.parquet` being filled.
#[derive(Default)]
struct HitColumns {
    run: Vec<i64>,
    point: Vec<i64>,
    start: Vec<i32>,
    direction: Vec<i32>,
    period: Vec<i32>,
    states: [Vec<f64>; 8],
}

impl HitColumns {
    fn len(&self) -> usize {
        self.run.len()
    }

    fn write<W: std::io::Write + Send>(
        &mut self,
        w: &mut SerializedFileWriter<W>,
    ) -> anyhow::Result<()> {
        let mut rg = w.next_row_group()?;
        let mut k = 0;
        while let Some(mut col) = rg.next_column()? {
            match k {
                0 => col
                    .typed::<Int64Type>()
                    .write_batch(&self.run, None, None)?,
                1 => col
                    .typed::<Int64Type>()
                    .write_batch(&self.point, None, None)?,
                2 => col
                    .typed::<Int32Type>()
                    .write_batch(&self.start, None, None)?,
                3 => col
                    .typed::<Int32Type>()
                    .write_batch(&self.direction, None, None)?,
                4 => col
                    .typed::<Int32Type>()
                    .write_batch(&self.period, None, None)?,
                c => col
                    .typed::<DoubleType>()
                    .write_batch(&self.states[c - 5], None, None)?,
            };
            col.close()?;
            k += 1;
        }
        rg.close()?;
        *self = HitColumns::default();
        Ok(())
    }
}

/// `hits.parquet` being written: one row per section hit, with its run, point, start,
/// direction (0 forward, 1 backward), forcing period and the 8 state components (f32
/// engines' values widened exactly), in row groups of 2^20 hits so memory stays bounded;
/// through `.partial`, fsync'd and renamed by [`HitsWriter::finish`].
pub struct HitsWriter {
    w: SerializedFileWriter<std::fs::File>,
    cols: HitColumns,
    partial: PathBuf,
    out: PathBuf,
    total: u64,
}

impl HitsWriter {
    pub fn create(out: &Path) -> anyhow::Result<HitsWriter> {
        let fields: Vec<String> = crate::model::STATE_NAMES
            .iter()
            .map(|n| format!("REQUIRED DOUBLE {n};"))
            .collect();
        let schema = format!(
            "message hits {{ REQUIRED INT64 run; REQUIRED INT64 point; REQUIRED INT32 start; REQUIRED INT32 direction; REQUIRED INT32 period; {} }}",
            fields.join(" ")
        );
        let partial = PathBuf::from(format!("{}.partial", out.display()));
        let file = crate::outputs::create_fresh(&partial)?;
        let props = properties_for(&crate::model::STATE_NAMES);
        let w = SerializedFileWriter::new(file, Arc::new(parse_message_type(&schema)?), props)?;
        Ok(HitsWriter {
            w,
            cols: HitColumns::default(),
            partial,
            out: out.to_path_buf(),
            total: 0,
        })
    }

    /// One hit of run `run` (which is `rp`) at forcing period `period`.
    pub fn push(
        &mut self,
        run: u64,
        rp: crate::plan::RunPoint,
        period: u32,
        state: &crate::model::State<f64>,
    ) -> anyhow::Result<()> {
        let c = &mut self.cols;
        c.run.push(run as i64);
        c.point.push(rp.point as i64);
        c.start.push(rp.start as i32);
        c.direction.push(rp.backward as i32);
        c.period.push(period as i32);
        for (col, x) in c.states.iter_mut().zip(state) {
            col.push(*x);
        }
        self.total += 1;
        if c.len() >= HIT_ROW_GROUP {
            c.write(&mut self.w)?;
        }
        Ok(())
    }

    /// Write what is buffered, fsync and rename; returns the rows written.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        if self.cols.len() > 0 {
            self.cols.write(&mut self.w)?;
        }
        let file = self.w.into_inner()?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&self.partial, &self.out)?;
        Ok(self.total)
    }
}
