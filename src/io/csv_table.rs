//! Numeric CSV tables read by column name, with errors that name the file,
//! the line and the column, and a writer whose numbers round-trip.
//!
//! A [`TableSpec`] says which columns a caller needs (`required`), may use
//! (`optional`) and knows but does not want (`ignored`); every other column
//! is *passed through*: kept as the raw text of each field, in input order,
//! so a tool can copy it to its output unchanged (e.g. a time column).
//!
//! ```
//! use puma_mpc::io::{read_numeric_table_from, TableSpec};
//!
//! let spec = TableSpec::new().required(["q1", "q2"]).optional(["qd1"]);
//! let table = read_numeric_table_from("t,q2,q1\n0.5,2,1\n".as_bytes(), "x.csv", &spec).unwrap();
//! assert_eq!(table.row(0), &[1.0, 2.0]);
//! assert_eq!(table.passthrough_names(), &["t".to_string()]);
//! assert_eq!(table.passthrough_row(0), &["0.5".to_string()]);
//!
//! let err = read_numeric_table_from("q1,q2\n1,NaN\n".as_bytes(), "x.csv", &spec).unwrap_err();
//! assert_eq!(err.to_string(), "x.csv:2: column `q2`: not a finite number");
//! ```

use std::collections::HashMap;
use std::fmt;
use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;

/// A problem with a user's input file: which file, where, and why.
///
/// Displays as one line: `file:line: column `name`: reason`, leaving out
/// the parts that are unknown (`file: reason`, `file:line: reason`); control
/// characters in any part (a column name or value quoted from the file)
/// are written as escapes ([`super::printable`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputError {
    /// The file as the user named it.
    pub file: String,
    /// 1-based line number in the file, if the problem is on one line.
    pub line: Option<u64>,
    /// The column's header name, if the problem is in one column.
    pub column: Option<String>,
    /// What is wrong, lower case, no trailing full stop.
    pub reason: String,
}

impl InputError {
    /// An error at a line and column.
    pub fn at(file: &str, line: u64, column: &str, reason: impl Into<String>) -> Self {
        InputError {
            file: file.to_string(),
            line: Some(line),
            column: Some(column.to_string()),
            reason: reason.into(),
        }
    }

    /// An error on a whole line.
    pub fn at_line(file: &str, line: u64, reason: impl Into<String>) -> Self {
        InputError {
            file: file.to_string(),
            line: Some(line),
            column: None,
            reason: reason.into(),
        }
    }

    /// An error about the whole file.
    pub fn in_file(file: &str, reason: impl Into<String>) -> Self {
        InputError {
            file: file.to_string(),
            line: None,
            column: None,
            reason: reason.into(),
        }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use super::printable;
        write!(f, "{}", printable(&self.file))?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(column) = &self.column {
            write!(f, ": column `{}`", printable(column))?;
        }
        write!(f, ": {}", printable(&self.reason))
    }
}

impl std::error::Error for InputError {}

/// Which columns a reader wants, by header name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TableSpec {
    /// Numeric columns that must be present.
    pub required: Vec<String>,
    /// Numeric columns read when present.
    pub optional: Vec<String>,
    /// Columns that are neither read nor passed through when present.
    pub ignored: Vec<String>,
}

impl TableSpec {
    /// An empty spec: every column is passed through.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds required numeric columns.
    pub fn required<S: Into<String>>(mut self, names: impl IntoIterator<Item = S>) -> Self {
        self.required.extend(names.into_iter().map(Into::into));
        self
    }

    /// Adds optional numeric columns.
    pub fn optional<S: Into<String>>(mut self, names: impl IntoIterator<Item = S>) -> Self {
        self.optional.extend(names.into_iter().map(Into::into));
        self
    }

    /// Adds columns to drop.
    pub fn ignored<S: Into<String>>(mut self, names: impl IntoIterator<Item = S>) -> Self {
        self.ignored.extend(names.into_iter().map(Into::into));
        self
    }
}

/// A table read against a [`TableSpec`]: finite numbers for the requested
/// columns, raw text for the pass-through ones, and each row's source line.
#[derive(Clone, Debug, PartialEq)]
pub struct NumericTable {
    source: String,
    names: Vec<String>,
    values: Vec<f64>,
    passthrough_names: Vec<String>,
    passthrough: Vec<String>,
    lines: Vec<u64>,
}

impl NumericTable {
    /// The file name used in errors.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Number of data rows.
    pub fn n_rows(&self) -> usize {
        self.lines.len()
    }

    /// The numeric columns held: the required ones in spec order, then the
    /// optional ones that were present, in spec order.
    pub fn column_names(&self) -> &[String] {
        &self.names
    }

    /// Index of a numeric column in [`Self::row`], if held.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Whether a numeric column is held.
    pub fn has_column(&self, name: &str) -> bool {
        self.column_index(name).is_some()
    }

    /// The numeric values of row `r`, in [`Self::column_names`] order.
    pub fn row(&self, r: usize) -> &[f64] {
        let w = self.names.len();
        &self.values[r * w..(r + 1) * w]
    }

    /// One column's values, if held.
    pub fn column(&self, name: &str) -> Option<impl Iterator<Item = f64> + '_> {
        let c = self.column_index(name)?;
        let w = self.names.len();
        Some((0..self.n_rows()).map(move |r| self.values[r * w + c]))
    }

    /// Names of the pass-through columns, in input order.
    pub fn passthrough_names(&self) -> &[String] {
        &self.passthrough_names
    }

    /// The raw pass-through fields of row `r`.
    pub fn passthrough_row(&self, r: usize) -> &[String] {
        let w = self.passthrough_names.len();
        &self.passthrough[r * w..(r + 1) * w]
    }

    /// The 1-based line of the input on which row `r` starts (for errors a
    /// caller finds later, e.g. a time column that goes backwards).
    pub fn line(&self, r: usize) -> u64 {
        self.lines[r]
    }
}

/// Reads a numeric table from a file; errors name the file as `path` is
/// displayed.
pub fn read_numeric_table(path: &Path, spec: &TableSpec) -> Result<NumericTable, InputError> {
    let name = path.display().to_string();
    let file =
        File::open(path).map_err(|e| InputError::in_file(&name, format!("cannot open: {e}")))?;
    read_numeric_table_from(file, &name, spec)
}

/// Reads a numeric table from any reader; `source` names it in errors.
///
/// The first line is the header. Header names are trimmed of surrounding
/// white space; numeric fields are too. Blank lines are skipped. Every row
/// must have as many fields as the header, and every requested field must
/// parse as a finite number.
pub fn read_numeric_table_from<R: Read>(
    reader: R,
    source: &str,
    spec: &TableSpec,
) -> Result<NumericTable, InputError> {
    // Read whole: the csv crate reports a record's position *before* any
    // blank lines it skips, so true line numbers are recounted from bytes.
    let mut reader = reader;
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| InputError::in_file(source, format!("cannot read: {e}")))?;
    let mut lines_at = LineCounter::default();
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::Headers)
        .from_reader(bytes.as_slice());
    let csv_error = |e: csv::Error| {
        let line = e.position().map(|p| {
            let end = (p.byte() as usize).min(bytes.len());
            1 + bytes[..end].iter().filter(|&&b| b == b'\n').count() as u64
        });
        let reason = match e.kind() {
            csv::ErrorKind::Utf8 { .. } => "not valid UTF-8 text".to_string(),
            csv::ErrorKind::Io(io) => format!("cannot read: {io}"),
            _ => format!("malformed CSV: {e}"),
        };
        InputError {
            file: source.to_string(),
            line,
            column: None,
            reason,
        }
    };
    let header = csv.headers().map_err(csv_error)?.clone();
    if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
        return Err(InputError::at_line(
            source,
            1,
            "no header line (the file is empty)",
        ));
    }
    let mut by_name: HashMap<&str, usize> = HashMap::new();
    for (i, name) in header.iter().enumerate() {
        if by_name.insert(name, i).is_some() {
            return Err(InputError::at(source, 1, name, "duplicate column name"));
        }
    }
    let mut names = Vec::new();
    let mut field_of = Vec::new();
    for name in &spec.required {
        match by_name.get(name.as_str()) {
            Some(&i) => {
                names.push(name.clone());
                field_of.push(i);
            }
            None => return Err(InputError::at(source, 1, name, "missing column")),
        }
    }
    for name in &spec.optional {
        if let Some(&i) = by_name.get(name.as_str()) {
            if !names.contains(name) {
                names.push(name.clone());
                field_of.push(i);
            }
        }
    }
    let known = |n: &str| names.iter().any(|x| x == n) || spec.ignored.iter().any(|x| x == n);
    let passthrough_fields: Vec<usize> =
        (0..header.len()).filter(|&i| !known(&header[i])).collect();
    let passthrough_names = passthrough_fields
        .iter()
        .map(|&i| header[i].to_string())
        .collect();

    let mut table = NumericTable {
        source: source.to_string(),
        names,
        values: Vec::new(),
        passthrough_names,
        passthrough: Vec::new(),
        lines: Vec::new(),
    };
    let mut record = csv::StringRecord::new();
    while csv.read_record(&mut record).map_err(csv_error)? {
        let line = record
            .position()
            .map_or(0, |p| lines_at.line_of_record(&bytes, p.byte() as usize));
        if record.len() != header.len() {
            return Err(InputError::at_line(
                source,
                line,
                format!(
                    "expected {} fields (as in the header), found {}",
                    header.len(),
                    record.len()
                ),
            ));
        }
        for (k, &i) in field_of.iter().enumerate() {
            let text = record[i].trim();
            let column = &table.names[k];
            let value = parse_finite(text)
                .map_err(|reason| InputError::at(source, line, column, reason))?;
            table.values.push(value);
        }
        table
            .passthrough
            .extend(passthrough_fields.iter().map(|&i| record[i].to_string()));
        table.lines.push(line);
    }
    Ok(table)
}

/// Incremental byte-offset → line-number map over one buffer (offsets
/// queried in increasing order).
#[derive(Default)]
struct LineCounter {
    offset: usize,
    line: u64,
}

impl LineCounter {
    /// The line on which the record at or after `offset` starts: blank lines
    /// at `offset` are skipped, as the CSV reader does.
    fn line_of_record(&mut self, bytes: &[u8], offset: usize) -> u64 {
        let offset = offset.min(bytes.len());
        if offset < self.offset {
            *self = LineCounter::default();
        }
        self.line += bytes[self.offset..offset]
            .iter()
            .filter(|&&b| b == b'\n')
            .count() as u64;
        let mut at = offset;
        while at < bytes.len() && (bytes[at] == b'\n' || bytes[at] == b'\r') {
            if bytes[at] == b'\n' {
                self.line += 1;
            }
            at += 1;
        }
        self.offset = at;
        self.line + 1
    }
}

/// Parses one numeric field; the error is the reason, for an [`InputError`].
pub fn parse_finite(text: &str) -> Result<f64, String> {
    if text.is_empty() {
        return Err("empty value".to_string());
    }
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("not a finite number".to_string()),
        Err(_) => Err(format!("not a number: `{}`", super::printable(text))),
    }
}

/// Formats a float like C's `%.17g`: 17 significant digits (enough for every
/// f64 to read back bit-identically), trailing zeros removed, scientific
/// notation below 1e-4 and from 1e17 on.
pub fn format_f64(x: f64) -> String {
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.to_string();
    }
    if !x.is_finite() {
        return format!("{x}");
    }
    let sci = format!("{x:.16e}");
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-4..17).contains(&exp) {
        let fixed = format!("{:.*}", (16 - exp) as usize, x);
        trim_fraction(&fixed).to_string()
    } else {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim_fraction(mantissa), exp.abs())
    }
}

fn trim_fraction(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// Writes a CSV table: a header, then rows of pass-through text followed by
/// numbers in [`format_f64`] form.
pub struct CsvTableWriter<W: Write> {
    inner: csv::Writer<W>,
    width: usize,
    buffer: Vec<String>,
}

impl<W: Write> CsvTableWriter<W> {
    /// Starts a table on `writer` and writes the header.
    pub fn new<S: AsRef<str>>(writer: W, header: &[S]) -> std::io::Result<Self> {
        let mut inner = csv::WriterBuilder::new()
            .flexible(false)
            .from_writer(writer);
        inner
            .write_record(header.iter().map(|s| s.as_ref()))
            .map_err(into_io)?;
        Ok(CsvTableWriter {
            inner,
            width: header.len(),
            buffer: Vec::with_capacity(header.len()),
        })
    }

    /// Writes one row: `text` fields first, then `values`. Their total must
    /// equal the header's width.
    pub fn write_row<S: AsRef<str>>(&mut self, text: &[S], values: &[f64]) -> std::io::Result<()> {
        if text.len() + values.len() != self.width {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "row has {} fields, header has {}",
                    text.len() + values.len(),
                    self.width
                ),
            ));
        }
        self.buffer.clear();
        self.buffer
            .extend(text.iter().map(|s| s.as_ref().to_string()));
        self.buffer.extend(values.iter().map(|&v| format_f64(v)));
        self.inner.write_record(&self.buffer).map_err(into_io)
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(self) -> std::io::Result<W> {
        self.inner
            .into_inner()
            .map_err(|e| std::io::Error::other(e.to_string()))
    }
}

fn into_io(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(io) => io,
        other => std::io::Error::other(format!("{other:?}")),
    }
}
