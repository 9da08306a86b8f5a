//! Files in and out: CSV tables read by column name with file/line/column
//! errors, CSV and JSON writers, NumPy export, and run directories written
//! atomically.

pub mod atomic;
pub mod csv_table;
pub mod npy;
pub mod run_dir;
pub mod run_files;

use std::borrow::Cow;

use sha2::{Digest, Sha256};

/// The SHA-256 of `bytes`, as lower-case hex: what a run records of the
/// files it read (the URDF, the reference) so that its `config.toml` can
/// tell when one has changed.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

pub use atomic::{write_atomically, OutputError};
pub use csv_table::{
    format_f64, parse_finite, read_numeric_table, read_numeric_table_from, CsvTableWriter,
    InputError, NumericTable, TableSpec,
};

/// `text` with its control characters (line breaks, tabs, NUL, …) written
/// as escapes (`\n`, `\t`, `\u{0}`), everything else as is: what an error
/// message quoting a user's input uses, so that it stays on one line.
pub fn printable(text: &str) -> Cow<'_, str> {
    if !text.chars().any(char::is_control) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}
