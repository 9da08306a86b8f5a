//! Dynamics quantities along a trajectory table (the library side of
//! `puma-mpc dynamics`, in the spirit of the Robotics Toolbox's `rne`,
//! `inertia`, `gravload` and `fkine` applied to a trajectory).
//!
//! Input columns are found by name: `q1..qn` always, `qd1..qdn` and
//! `qdd1..qddn` for torque, n the arm's joint count. Matrix columns are
//! `M11..Mnn` (row, column), written `M1_10` with an underscore when n ≥ 10
//! so that every name reads one way. Joint columns (`q*`, `qd*`, `qdd*`) and columns
//! named like an output column are never copied to the output; every other
//! column (e.g. `t`) is passed through unchanged, first, followed by the
//! quantity's columns.

use std::fmt;
use std::io::Write;
use std::path::Path;

use super::arm_model::Arm;
use super::dynamics::DynamicsOptions;
use crate::io::{
    read_numeric_table, write_atomically, CsvTableWriter, InputError, NumericTable, OutputError,
    TableSpec,
};

/// What to compute at each row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Inverse dynamics τ(q, q̇, q̈): columns `tau1..taun`.
    Torque,
    /// M(q), row-major: `M11..Mnn`.
    Inertia,
    /// Gravity load g(q): `g1..gn`.
    Gravity,
    /// End-effector pose, row-major 4×4: `T11..T44`.
    Pose,
}

impl Quantity {
    /// Names of the output columns for an arm of `n` joints.
    pub fn output_columns(self, n: usize) -> Vec<String> {
        match self {
            Quantity::Torque => joint_names("tau", n),
            Quantity::Inertia => matrix_names("M", n),
            Quantity::Gravity => joint_names("g", n),
            Quantity::Pose => matrix_names("T", 4),
        }
    }

    /// The input columns this quantity reads, and the columns it drops: the
    /// joint columns it does not need, and any column named like one of its
    /// outputs (the output replaces it rather than appearing twice).
    pub fn input_spec(self, n: usize) -> TableSpec {
        let q = joint_names("q", n);
        let rates = joint_names("qd", n)
            .into_iter()
            .chain(joint_names("qdd", n));
        let spec = match self {
            Quantity::Torque => TableSpec::new().required(q).required(rates),
            _ => TableSpec::new().required(q).ignored(rates),
        };
        spec.ignored(self.output_columns(n))
    }
}

/// `prefix1..prefixn`.
pub fn joint_names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("{prefix}{j}")).collect()
}

/// `prefix11..prefixnn`, row-major; `prefix1_1..` when n ≥ 10 (else M111
/// could be M1,11 or M11,1).
pub fn matrix_names(prefix: &str, n: usize) -> Vec<String> {
    let sep = if n >= 10 { "_" } else { "" };
    (1..=n)
        .flat_map(|i| (1..=n).map(move |j| format!("{prefix}{i}{sep}{j}")))
        .collect()
}

/// A computed table: pass-through names and text, then the quantity's
/// columns (row-major values).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantityTable {
    /// Full output header: pass-through columns, then the quantity's.
    pub header: Vec<String>,
    /// Width of the numeric part.
    pub width: usize,
    /// Numeric values, `width` per row.
    pub values: Vec<f64>,
}

/// Evaluates `quantity` at every row of `table` (read with
/// [`Quantity::input_spec`]). `opts` applies to torque (all fields) and
/// inertia (armature only).
pub fn evaluate(
    arm: &Arm,
    table: &NumericTable,
    quantity: Quantity,
    opts: &DynamicsOptions,
) -> QuantityTable {
    let n = arm.dof();
    let columns = quantity.output_columns(n);
    let width = columns.len();
    let mut header = table.passthrough_names().to_vec();
    header.extend(columns);
    let mut values = vec![0.0; width * table.n_rows()];
    for (r, out) in values.chunks_exact_mut(width).enumerate() {
        let row = table.row(r);
        let block = |k: usize| &row[n * k..n * (k + 1)];
        let q = block(0);
        match quantity {
            Quantity::Torque => arm.rne_into(q, block(1), block(2), opts, out),
            Quantity::Inertia => arm.inertia_into(q, opts.armature, out),
            Quantity::Gravity => arm.gravity_into(q, out),
            Quantity::Pose => {
                let t = arm.fkine_slice(q);
                for (k, v) in out.iter_mut().enumerate() {
                    *v = t[(k / 4, k % 4)];
                }
            }
        }
    }
    QuantityTable {
        header,
        width,
        values,
    }
}

/// What can go wrong in [`run_dynamics`]: both are the user's to fix.
#[derive(Debug)]
pub enum DynamicsToolError {
    /// The input table is unreadable or malformed.
    Input(InputError),
    /// The output could not be written.
    Output(OutputError),
}

impl fmt::Display for DynamicsToolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DynamicsToolError::Input(e) => e.fmt(f),
            DynamicsToolError::Output(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for DynamicsToolError {}

/// Writes a computed table as CSV (17 significant digits).
pub fn write_quantity_table<W: Write>(
    out: W,
    input: &NumericTable,
    table: &QuantityTable,
) -> std::io::Result<W> {
    let mut writer = CsvTableWriter::new(out, &table.header)?;
    for r in 0..input.n_rows() {
        let values = &table.values[r * table.width..(r + 1) * table.width];
        writer.write_row(input.passthrough_row(r), values)?;
    }
    writer.finish()
}

/// Reads `input`, evaluates `quantity` at every row, and writes the result
/// to `output` (atomically) or, when `None`, to `stdout`. Returns the number
/// of rows. The input is read and checked whole before anything is written.
pub fn run_dynamics<W: Write>(
    arm: &Arm,
    input: &Path,
    output: Option<&Path>,
    stdout: W,
    quantity: Quantity,
    opts: &DynamicsOptions,
) -> Result<usize, DynamicsToolError> {
    let table = read_numeric_table(input, &quantity.input_spec(arm.dof()))
        .map_err(DynamicsToolError::Input)?;
    let result = evaluate(arm, &table, quantity, opts);
    match output {
        Some(path) => {
            write_atomically(path, |w| {
                write_quantity_table(w, &table, &result).map(|_| ())
            })
            .map_err(DynamicsToolError::Output)?;
        }
        None => {
            let written = write_quantity_table(stdout, &table, &result).and_then(|mut w| w.flush());
            match written {
                // The reader went away (e.g. `| head`): nothing left to report.
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                other => other.map_err(|e| {
                    DynamicsToolError::Output(OutputError {
                        file: "<stdout>".to_string(),
                        reason: format!("cannot write: {e}"),
                    })
                })?,
            }
        }
    }
    Ok(table.n_rows())
}
