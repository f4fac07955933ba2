//! `summary.parquet` beside `summary.csv`: the same columns, typed, for pandas/pyarrow and
//! polars (`pd.read_parquet`, `pl.read_parquet`).
//!
//! Written from the finished `summary.csv` (the one source of the rows), through
//! `.partial`, fsync'd and renamed. Types by column: `point` INT64; `period`, `attractors`
//! INT32; `status`, `class`, `direction` UTF8 strings; every other column DOUBLE. Every
//! column is OPTIONAL: an empty CSV field (an exponent a diverged point lacks) is a null.
//! The `parquet` crate (Apache Arrow's Rust implementation), its low-level column writer,
//! no compression codec: the file stays readable by any Parquet reader.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;

/// A column's Parquet type.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Int64,
    Int32,
    Text,
    Double,
}

fn kind(name: &str) -> Kind {
    match name {
        "point" => Kind::Int64,
        "period" | "attractors" => Kind::Int32,
        "status" | "class" | "direction" => Kind::Text,
        _ => Kind::Double,
    }
}

/// The Parquet file beside a CSV table (`summary.csv` -> `summary.parquet`).
pub fn parquet_path(csv: &Path) -> PathBuf {
    csv.with_extension("parquet")
}

/// Write `summary.parquet` beside `csv`.
pub fn write_beside(csv: &Path) -> anyhow::Result<PathBuf> {
    let mut r =
        csv::Reader::from_path(csv).map_err(|e| anyhow::anyhow!("{}: {e}", csv.display()))?;
    let names: Vec<String> = r.headers()?.iter().map(String::from).collect();
    let mut cols: Vec<Vec<String>> = vec![Vec::new(); names.len()];
    for rec in r.records() {
        for (c, v) in cols.iter_mut().zip(rec?.iter()) {
            c.push(v.to_string());
        }
    }
    let fields: Vec<String> = names
        .iter()
        .map(|n| {
            let t = match kind(n) {
                Kind::Int64 => "INT64",
                Kind::Int32 => "INT32",
                Kind::Text => "BYTE_ARRAY",
                Kind::Double => "DOUBLE",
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
    let file = std::fs::File::create(&partial)?;
    let mut w =
        SerializedFileWriter::new(file, schema, Arc::new(WriterProperties::builder().build()))?;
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
