//! # Output tables: CSV, Parquet or both
//!
//! `skein run` writes each of its tables (`trajectory`, `metrics`) one row
//! at a time through a [`Table`], as `STEM.csv`, `STEM.parquet` or both
//! (`[output] format`, [`OutputFormat`]). Both files hold the same columns
//! and the same values:
//!
//! - CSV: a header line, then one line per row, numbers in Rust's shortest
//!   round-trip form (`{}` of `f64`), so parsing the text gives back the
//!   bits that were written.
//! - Parquet: typed columns, [`ColumnKind::Float`] as `DOUBLE` (Arrow
//!   `Float64`; dictionary-encoded where values repeat, as the
//!   trajectory's `t`, plain otherwise), [`ColumnKind::Int`] as `INT64`
//!   (delta-encoded), [`ColumnKind::Text`] as a dictionary of UTF-8
//!   strings (Arrow `Dictionary<Int32, Utf8>`), none nullable;
//!   Snappy-compressed pages.
//!
//! Parquet rows are appended to Arrow column builders; every
//! `row_group_rows` rows (default [`DEFAULT_ROW_GROUP_ROWS`] = 65 536) the
//! builders become one record batch, written out as one row group, and
//! start again empty. Memory therefore holds at most one row group of
//! values (and its encoded pages), plus the file's footer metadata, which
//! Parquet keeps until the file is closed: under 1 kB per column per row
//! group (measured: peak RSS 7.2 MB higher for 8617 more column chunks,
//! 0.85 kB each; at the default size about 0.1 byte per row, against 45
//! bytes of values). [`Table::finish`] writes the last, partial row group and
//! the footer; a run calls it on every path that publishes its folder
//! (completed, failed, interrupted), so a published Parquet file is always
//! complete and readable.
//!
//! ## References
//! - Apache Parquet file format, <https://parquet.apache.org/docs/file-format/>
//!   (row groups, column chunks, footer).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow_array::builder::{Float64Builder, Int64Builder, StringDictionaryBuilder};
use arrow_array::types::Int32Type;
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, Encoding};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use crate::scenario::OutputFormat;

/// Rows per Parquet row group unless `[output] row_group_rows` says
/// otherwise: 65 536, about 3 MB of values for a 2-D trajectory (7 columns,
/// 45 bytes a row), in the range Parquet readers handle well.
pub const DEFAULT_ROW_GROUP_ROWS: usize = skein_scenario::scenario::DEFAULT_ROW_GROUP_ROWS;

/// Initial capacity of a column builder, at most: a huge `row_group_rows`
/// must not reserve its memory before any row exists.
const BUILDER_CAPACITY: usize = 65_536;

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// A number: Parquet `DOUBLE`.
    Float,
    /// A whole number (an id, a count): Parquet `INT64`.
    Int,
    /// A short string from a small set (a role): dictionary-encoded UTF-8.
    Text,
}

impl ColumnKind {
    fn data_type(self) -> DataType {
        match self {
            ColumnKind::Float => DataType::Float64,
            ColumnKind::Int => DataType::Int64,
            ColumnKind::Text => DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8)),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ColumnKind::Float => "number",
            ColumnKind::Int => "whole number",
            ColumnKind::Text => "string",
        }
    }
}

/// A column: its name (the CSV header), kind and whether its values repeat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: ColumnKind,
    /// Few distinct values, each on many rows (a time shared by a block of
    /// rows, a role): Parquet dictionary encoding. Otherwise (a coordinate)
    /// a dictionary would hold every value once more, so a number column
    /// is written plain. [`ColumnKind::Int`] columns are always written as
    /// deltas (`DELTA_BINARY_PACKED`), [`ColumnKind::Text`] ones always
    /// with a dictionary.
    pub repeats: bool,
}

impl Column {
    /// A [`ColumnKind::Float`] column of distinct values.
    pub fn float(name: impl Into<String>) -> Self {
        Self { name: name.into(), kind: ColumnKind::Float, repeats: false }
    }

    /// A [`ColumnKind::Int`] column.
    pub fn int(name: impl Into<String>) -> Self {
        Self { name: name.into(), kind: ColumnKind::Int, repeats: false }
    }

    /// A [`ColumnKind::Text`] column (repeating).
    pub fn text(name: impl Into<String>) -> Self {
        Self { name: name.into(), kind: ColumnKind::Text, repeats: true }
    }

    /// The same column, marked as repeating its values.
    pub fn repeating(self) -> Self {
        Self { repeats: true, ..self }
    }
}

/// One value of a row.
#[derive(Debug, Clone, Copy)]
enum Value<'a> {
    Float(f64),
    Int(i64),
    Text(&'a str),
}

/// One table being written, as CSV, Parquet or both.
pub struct Table {
    columns: Vec<Column>,
    csv: Option<BufWriter<File>>,
    parquet: Option<ParquetTable>,
    /// Column of the next value.
    col: usize,
}

impl Table {
    /// Creates `dir/STEM.csv` (with its header) and/or `dir/STEM.parquet`.
    pub fn create(
        dir: &Path,
        stem: &str,
        columns: Vec<Column>,
        format: OutputFormat,
        row_group_rows: usize,
    ) -> Result<Self> {
        let create = |ext: &str| -> Result<File> {
            let path = dir.join(format!("{stem}.{ext}"));
            File::create(&path).with_context(|| format!("creating {}", path.display()))
        };
        let csv = if format.csv() {
            let mut w = BufWriter::new(create("csv")?);
            let header: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
            writeln!(w, "{}", header.join(",")).with_context(|| format!("writing {stem}.csv"))?;
            Some(w)
        } else {
            None
        };
        let parquet = if format.parquet() {
            let file = create("parquet")?;
            Some(
                ParquetTable::new(file, &columns, row_group_rows)
                    .with_context(|| format!("creating {stem}.parquet"))?,
            )
        } else {
            None
        };
        Ok(Self { columns, csv, parquet, col: 0 })
    }

    /// Appends a number to the row.
    pub fn float(&mut self, v: f64) -> io::Result<()> {
        self.value(Value::Float(v))
    }

    /// Appends a whole number to the row.
    pub fn int(&mut self, v: i64) -> io::Result<()> {
        self.value(Value::Int(v))
    }

    /// Appends a string to the row.
    pub fn text(&mut self, v: &str) -> io::Result<()> {
        self.value(Value::Text(v))
    }

    fn value(&mut self, v: Value<'_>) -> io::Result<()> {
        let Some(column) = self.columns.get(self.col) else {
            return Err(io::Error::other(format!("a row of more than {} values", self.columns.len())));
        };
        let found = match v {
            Value::Float(_) => ColumnKind::Float,
            Value::Int(_) => ColumnKind::Int,
            Value::Text(_) => ColumnKind::Text,
        };
        if found != column.kind {
            return Err(io::Error::other(format!(
                "column {}: expected a {}, found a {}",
                column.name,
                column.kind.name(),
                found.name()
            )));
        }
        if let Some(w) = &mut self.csv {
            if self.col > 0 {
                w.write_all(b",")?;
            }
            match v {
                Value::Float(x) => write!(w, "{x}")?,
                Value::Int(x) => write!(w, "{x}")?,
                Value::Text(s) => w.write_all(s.as_bytes())?,
            }
        }
        if let Some(p) = &mut self.parquet {
            p.builders[self.col].append(v)?;
        }
        self.col += 1;
        Ok(())
    }

    /// Ends the row: a line of the CSV file, a row of the current Parquet
    /// row group (written out once it holds `row_group_rows` rows).
    pub fn end_row(&mut self) -> io::Result<()> {
        if self.col != self.columns.len() {
            return Err(io::Error::other(format!(
                "a row of {} values, expected {} ({})",
                self.col,
                self.columns.len(),
                self.columns.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(",")
            )));
        }
        self.col = 0;
        if let Some(w) = &mut self.csv {
            w.write_all(b"\n")?;
        }
        if let Some(p) = &mut self.parquet {
            p.end_row()?;
        }
        Ok(())
    }

    /// Flushes the CSV file; writes the last row group and the footer of
    /// the Parquet file and closes it. Fails on a row left unfinished
    /// (after an error of [`Table::float`] and the like: such a run is not
    /// published).
    pub fn finish(mut self) -> io::Result<()> {
        if self.col != 0 {
            return Err(io::Error::other(format!("a row left unfinished after {} values", self.col)));
        }
        if let Some(mut w) = self.csv.take() {
            w.flush()?;
        }
        if let Some(p) = self.parquet.take() {
            p.close()?;
        }
        Ok(())
    }
}

/// The Parquet side of a [`Table`].
struct ParquetTable {
    writer: ArrowWriter<File>,
    schema: SchemaRef,
    builders: Vec<Builder>,
    /// Complete rows in the builders.
    rows: usize,
    row_group_rows: usize,
}

impl ParquetTable {
    fn new(file: File, columns: &[Column], row_group_rows: usize) -> parquet::errors::Result<Self> {
        let row_group_rows = row_group_rows.max(1);
        let fields: Vec<Field> = columns.iter().map(|c| Field::new(&c.name, c.kind.data_type(), false)).collect();
        let schema = Arc::new(Schema::new(fields));
        let mut props = WriterProperties::builder();
        for c in columns {
            let path = || ColumnPath::from(c.name.as_str());
            match c.kind {
                // Ids and counts rise by small steps: deltas pack into a few bits.
                ColumnKind::Int => {
                    props = props
                        .set_column_dictionary_enabled(path(), false)
                        .set_column_encoding(path(), Encoding::DELTA_BINARY_PACKED);
                }
                ColumnKind::Float if !c.repeats => props = props.set_column_dictionary_enabled(path(), false),
                ColumnKind::Float | ColumnKind::Text => {}
            }
        }
        let props = props
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(row_group_rows))
            // Min/max per column chunk, not per page: a chunk of 65 536
            // numbers is one or two pages, so page statistics would repeat
            // the chunk's and add their footer memory to every row group.
            .set_statistics_enabled(EnabledStatistics::Chunk)
            .build();
        let writer = ArrowWriter::try_new(file, Arc::clone(&schema), Some(props))?;
        let capacity = row_group_rows.min(BUILDER_CAPACITY);
        let builders = columns.iter().map(|c| Builder::new(c.kind, capacity)).collect();
        Ok(Self { writer, schema, builders, rows: 0, row_group_rows })
    }

    fn end_row(&mut self) -> io::Result<()> {
        self.rows += 1;
        if self.rows >= self.row_group_rows { self.write_batch() } else { Ok(()) }
    }

    /// Writes the complete rows of the builders as one record batch.
    fn write_batch(&mut self) -> io::Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let arrays: Vec<ArrayRef> = self.builders.iter_mut().map(Builder::finish).collect();
        self.rows = 0;
        let batch = RecordBatch::try_new(Arc::clone(&self.schema), arrays).map_err(io::Error::other)?;
        self.writer.write(&batch).map_err(io::Error::other)?;
        // One batch is one row group, so memory holds one at most.
        self.writer.flush().map_err(io::Error::other)
    }

    fn close(mut self) -> io::Result<()> {
        self.write_batch()?;
        self.writer.close().map_err(io::Error::other)?;
        Ok(())
    }
}

/// The Arrow builder of one column.
enum Builder {
    Float(Float64Builder),
    Int(Int64Builder),
    Text(StringDictionaryBuilder<Int32Type>),
}

impl Builder {
    fn new(kind: ColumnKind, capacity: usize) -> Self {
        match kind {
            ColumnKind::Float => Builder::Float(Float64Builder::with_capacity(capacity)),
            ColumnKind::Int => Builder::Int(Int64Builder::with_capacity(capacity)),
            ColumnKind::Text => Builder::Text(StringDictionaryBuilder::new()),
        }
    }

    /// Appends `v`, of the builder's kind ([`Table::value`] checks it).
    fn append(&mut self, v: Value<'_>) -> io::Result<()> {
        match (self, v) {
            (Builder::Float(b), Value::Float(x)) => b.append_value(x),
            (Builder::Int(b), Value::Int(x)) => b.append_value(x),
            (Builder::Text(b), Value::Text(s)) => {
                b.append(s).map_err(io::Error::other)?;
            }
            (_, v) => return Err(io::Error::other(format!("{v:?}: not of the column's kind"))),
        }
        Ok(())
    }

    fn finish(&mut self) -> ArrayRef {
        use arrow_array::builder::ArrayBuilder;
        match self {
            Builder::Float(b) => ArrayBuilder::finish(b),
            Builder::Int(b) => ArrayBuilder::finish(b),
            Builder::Text(b) => ArrayBuilder::finish(b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, Int64Type};
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

    fn columns() -> Vec<Column> {
        vec![Column::float("t").repeating(), Column::int("id"), Column::text("role"), Column::float("x")]
    }

    fn row(t: &mut Table, k: i64) -> io::Result<()> {
        t.float(0.5 * k as f64)?;
        t.int(k)?;
        t.text(if k % 2 == 0 { "even" } else { "odd" })?;
        t.float(-(k as f64) / 3.0)?;
        t.end_row()
    }

    #[test]
    fn rows_come_back_in_row_groups_of_the_size_asked_for() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Table::create(dir.path(), "a", columns(), OutputFormat::Both, 2).unwrap();
        for k in 0..5 {
            row(&mut t, k).unwrap();
        }
        t.finish().unwrap();
        let csv = std::fs::read_to_string(dir.path().join("a.csv")).unwrap();
        assert_eq!(csv.lines().next(), Some("t,id,role,x"));
        assert_eq!(csv.lines().nth(4), Some("1.5,3,odd,-1"));
        let file = File::open(dir.path().join("a.parquet")).unwrap();
        let reader = ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
        let groups: Vec<i64> = reader.metadata().row_groups().iter().map(|g| g.num_rows()).collect();
        assert_eq!(groups, [2, 2, 1]);
        let batches: Vec<RecordBatch> = reader.build().unwrap().map(Result::unwrap).collect();
        let ids: Vec<i64> =
            batches.iter().flat_map(|b| b.column(1).as_primitive::<Int64Type>().values().to_vec()).collect();
        assert_eq!(ids, [0, 1, 2, 3, 4]);
        let x: Vec<f64> =
            batches.iter().flat_map(|b| b.column(3).as_primitive::<Float64Type>().values().to_vec()).collect();
        assert_eq!(x, [0.0, -1.0 / 3.0, -2.0 / 3.0, -1.0, -4.0 / 3.0]);
        assert_eq!(x[1].to_string(), csv.lines().nth(2).unwrap().rsplit(',').next().unwrap());
    }

    #[test]
    fn a_wrong_row_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = Table::create(dir.path(), "b", columns(), OutputFormat::Parquet, 10).unwrap();
        let e = t.text("late").unwrap_err().to_string();
        assert_eq!(e, "column t: expected a number, found a string");
        let mut t = Table::create(dir.path(), "c", columns(), OutputFormat::Csv, 10).unwrap();
        t.float(1.0).unwrap();
        let e = t.end_row().unwrap_err().to_string();
        assert!(e.starts_with("a row of 1 values, expected 4 (t,id,role,x)"), "{e}");
        let mut t = Table::create(dir.path(), "d", columns(), OutputFormat::Csv, 10).unwrap();
        row(&mut t, 0).unwrap();
        t.float(1.0).unwrap();
        assert_eq!(t.finish().unwrap_err().to_string(), "a row left unfinished after 1 values");
        // The kinds are checked for CSV alone too.
        let mut t = Table::create(dir.path(), "e", columns(), OutputFormat::Csv, 10).unwrap();
        t.float(0.0).unwrap();
        assert_eq!(t.float(1.0).unwrap_err().to_string(), "column id: expected a whole number, found a number");
        t.int(1).unwrap();
        t.text("x").unwrap();
        t.float(0.0).unwrap();
        assert_eq!(t.float(0.0).unwrap_err().to_string(), "a row of more than 4 values");
    }
}
