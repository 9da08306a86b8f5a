//! Files in and out: CSV tables read by column name with file/line/column
//! errors, CSV and JSON writers, NumPy export, and run directories written
//! atomically.

pub mod atomic;
pub mod csv_table;
pub mod npy;
pub mod run_dir;
pub mod run_files;

pub use atomic::{write_atomically, OutputError};
pub use csv_table::{
    format_f64, parse_finite, read_numeric_table, read_numeric_table_from, CsvTableWriter,
    InputError, NumericTable, TableSpec,
};
