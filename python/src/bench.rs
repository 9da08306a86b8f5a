//! The Rust side of the benchmarks (`examples/python/benchmark.py`): the
//! same work as `Controller.step` and `QpSolver.solve`, looped and timed
//! in Rust on the same inputs, so the script can report what the Python
//! binding adds. Not part of the API (underscored names).

use std::time::Instant;

use pyo3::prelude::*;

use puma_mpc::assembly::Assembly;
use puma_mpc::qp::{DenseRhs, QpSolver as _, QpStatus};

use crate::config::{config_arg, controller_config};
use crate::convert::{
    control_input, faer_matrix, floats, joint_rows, joint_vector, matrix, ref_point, value_error,
    Finite,
};

/// Runs the controller of `config` over the rows of `q`, `qref`, `qdref`,
/// `qddref` (each (k, n)) `repeats` times, from a reset each time; returns
/// each repeat's wall time [s] for the k steps, timed around the loop.
#[pyfunction]
#[pyo3(signature = (config, q, qref, qdref, qddref, repeats))]
pub fn _rust_controller_loop(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    q: &Bound<'_, PyAny>,
    qref: &Bound<'_, PyAny>,
    qdref: &Bound<'_, PyAny>,
    qddref: &Bound<'_, PyAny>,
    repeats: usize,
) -> PyResult<Vec<f64>> {
    let effective = controller_config(config_arg(config)?)?;
    let assembly = Assembly::of(&effective);
    let mut control = assembly
        .control_loop()
        .map_err(|e| value_error(e.to_string()))?;
    let n = assembly.arm().dof();
    let arrays = [
        floats(q, "q", Finite::All)?,
        floats(qref, "qref", Finite::All)?,
        floats(qdref, "qdref", Finite::All)?,
        floats(qddref, "qddref", Finite::All)?,
    ];
    let k = joint_rows(&arrays[0], "q", n)?.rows;
    for (a, name) in arrays.iter().zip(["q", "qref", "qdref", "qddref"]) {
        if joint_rows(a, name, n)?.rows != k {
            return Err(value_error(format!("{name}: expected {k} rows")));
        }
    }
    let s: Vec<&[f64]> = arrays.iter().map(|a| a.as_slice()).collect();
    py.detach(|| {
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            control.reset();
            let start = Instant::now();
            for r in 0..k {
                let row = |i: usize| &s[i][r * n..(r + 1) * n];
                let qm = joint_vector(row(0));
                let reference = ref_point(row(1), row(2), row(3));
                let out = control
                    .step(&control_input(&qm, None, &reference))
                    .map(|o| o.tau);
                std::hint::black_box(out.ok());
            }
            times.push(start.elapsed().as_secs_f64());
        }
        Ok(times)
    })
}

/// Replays the QPs `q` (k × n) and `b` (k × rows) through the solver of
/// `P`, `A`, `groups` as `bench-qp` does: `passes` passes, each from a cold
/// start and warm after every optimal solve, each solve timed alone;
/// returns each step's minimum over the passes [s] and its solution's
/// status per step (the last pass).
#[pyfunction]
#[pyo3(signature = (P, A, groups, q, b, passes))]
#[allow(non_snake_case)]
pub fn _rust_qp_replay(
    py: Python<'_>,
    P: &Bound<'_, PyAny>,
    A: &Bound<'_, PyAny>,
    groups: Option<&Bound<'_, PyAny>>,
    q: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    passes: usize,
) -> PyResult<(Vec<f64>, Vec<String>)> {
    let p = floats(P, "P", Finite::All)?;
    // Square (a (2, 3) P read as 2×2 of its 6 values was a panic).
    let (n, hessian) = crate::qp::hessian(&p)?;
    let a = floats(A, "A", Finite::All)?;
    let (rows, _) = matrix(&a, "A", Some(n))?;
    let data = puma_mpc::qp::QpData {
        hessian,
        constraints: faer_matrix(rows, n, a.as_slice()),
        row_groups: crate::qp::row_groups(groups)?,
    };
    let mut solver = puma_mpc::qp::ActiveSetSolver::new(&data, Default::default())
        .map_err(|e| value_error(e.to_string()))?;
    let qa = floats(q, "q", Finite::All)?;
    let (k, _) = matrix(&qa, "q", Some(n))?;
    let ba = floats(b, "b", Finite::OrPlusInf)?;
    let (kb, _) = matrix(&ba, "b", Some(rows))?;
    if kb != k {
        return Err(value_error(format!("b: expected {k} rows, got {kb}")));
    }
    let (qs, bs) = (qa.as_slice(), ba.as_slice());
    py.detach(|| {
        let mut best = vec![f64::INFINITY; k];
        let mut status = vec![String::new(); k];
        let mut theta = vec![0.0; n];
        for _ in 0..passes {
            let mut warm = false;
            for s in 0..k {
                let start = Instant::now();
                let info = solver.solve(
                    &qs[s * n..(s + 1) * n],
                    &DenseRhs(&bs[s * rows..(s + 1) * rows]),
                    warm,
                    &mut theta,
                );
                best[s] = best[s].min(start.elapsed().as_secs_f64());
                warm = info.status == QpStatus::Optimal;
                status[s] = info.status.as_str().to_string();
            }
        }
        Ok((best, status))
    })
}
