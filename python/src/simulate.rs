//! `puma_mpc.simulate` and `Run`: the CLI's `simulate` with the run kept in
//! memory (`puma_mpc::experiments::in_memory`), its directory written on
//! request by `Run.save`.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use puma_mpc::assembly::ReferenceText;
use puma_mpc::config::Overrides;
use puma_mpc::experiments::in_memory::{
    resolve, run_in_memory, save_run, stopped_by_hook, RunInMemory,
};
use puma_mpc::experiments::simulate::SimulateError;
use puma_mpc::reference::RefPoint;

use crate::config::{config_arg, config_dict};
use crate::convert::{
    array1, floats, joint_rows, json_to_py, ref_point_values, reference_csv, trajectory_dict,
    value_error, Finite,
};
use crate::errors::{reference_error, simulate_error};

/// What errors call a reference given as an array.
const REF_LABEL: &str = "ref array";

/// The message of a run stopped by a pending signal (Ctrl-C).
const INTERRUPTED: &str = "interrupted from Python";

/// Samples between two checks for a pending signal.
const SIGNAL_CHECK_SAMPLES: usize = 1024;

/// A finished simulation: `trajectory`, `summary`, `config`, `save(dir)`.
#[pyclass(module = "puma_mpc", frozen)]
pub struct Run {
    run: RunInMemory,
    /// The reference at each sample (q_d, q̇_d, q̈_d), as the controller saw it.
    reference: Vec<RefPoint>,
    trajectory: PyOnceLock<Py<PyDict>>,
}

/// `ref=` as what `resolve` takes: a file (`--ref`) or CSV text.
enum RefArg {
    Configured,
    File(PathBuf),
    Text(String),
}

fn is_path_like(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    Ok(obj.is_instance_of::<PyString>() || obj.hasattr("__fspath__")?)
}

/// Reads `ref=`: None, a path, a dict of columns, an `(array, names)` pair,
/// or a table with `.columns` and `.to_numpy()` (a pandas DataFrame).
fn ref_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<RefArg> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(RefArg::Configured);
    };
    if is_path_like(obj)? {
        return Ok(RefArg::File(obj.extract()?));
    }
    let (data, names): (Bound<'_, PyAny>, Vec<String>) =
        if let Ok(d) = obj.cast::<PyDict>() {
            let mut names = Vec::new();
            let columns = PyList::empty(obj.py());
            for (k, v) in d.iter() {
                names.push(k.extract().map_err(|_| {
                    value_error(format!("ref: column names must be strings, got {k}"))
                })?);
                let col = floats(&v, &format!("ref[{k}]"), Finite::All)?;
                if col.shape().len() != 1 {
                    return Err(value_error(format!(
                        "ref[{k}]: expected a 1-D column, got shape {}",
                        crate::convert::shape_text(&col.shape())
                    )));
                }
                columns.append(v)?;
            }
            let np = obj.py().import("numpy")?;
            let stacked = if names.is_empty() {
                np.call_method1("zeros", ((0, 0),))?
            } else {
                np.call_method1("column_stack", (columns,))
                    .map_err(|e| value_error(format!("ref: the columns differ in length ({e})")))?
            };
            (stacked, names)
        } else if let Ok(t) = obj.cast::<PyTuple>() {
            if t.len() != 2 {
                return Err(value_error(
                    "ref: expected a path, a dict of columns or an (array, names) pair",
                ));
            }
            let names: Vec<String> = t.get_item(1)?.extract().map_err(|_| {
                value_error("ref: the names of an (array, names) pair must be a list of strings")
            })?;
            (t.get_item(0)?, names)
        } else if obj.hasattr("columns")? && obj.hasattr("to_numpy")? {
            let names: Vec<String> = obj
                .getattr("columns")?
                .call_method0("tolist")?
                .extract()
                .map_err(|_| value_error("ref: the table's column names must be strings"))?;
            (obj.call_method0("to_numpy")?, names)
        } else {
            return Err(value_error(format!(
                "ref: expected a path, a dict of columns or an (array, names) pair, got a {}",
                obj.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            )));
        };
    let array = floats(&data, "ref", Finite::All)?;
    let rows = joint_rows(&array, "ref", names.len())?;
    if !rows.batched {
        return Err(value_error(format!(
            "ref: expected shape (rows, {}), one column per name, got {}",
            names.len(),
            crate::convert::shape_text(&array.shape())
        )));
    }
    if let Some(bad) = names
        .iter()
        .find(|n| n.is_empty() || n.contains([',', '"', '\n', '\r']))
    {
        return Err(value_error(format!(
            "ref: column name {bad:?} is empty or holds a comma, quote or line break"
        )));
    }
    Ok(RefArg::Text(reference_csv(
        array.as_slice(),
        rows.rows,
        &names,
    )))
}

/// An error of a reference given as an array names its row (0-based), not
/// a line of CSV text the user never saw.
fn ref_error(mut e: SimulateError) -> PyErr {
    if let Some(r) = reference_error(&mut e) {
        if r.file == REF_LABEL {
            if let Some(line) = r.line.take() {
                r.file = format!("{REF_LABEL} row {}", line.saturating_sub(2));
            }
        }
    }
    simulate_error(e)
}

/// The memory (bytes) the system can still give, from /proc/meminfo.
fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses a run whose record would not fit in memory (the CLI streams
/// its runs to disk; a `Run` holds every sample).
fn check_memory(config: &puma_mpc::config::EffectiveConfig) -> PyResult<()> {
    let per_sample =
        std::mem::size_of::<puma_mpc::sim::SampleRecord>() + std::mem::size_of::<RefPoint>();
    let need = config.n_samples() as f64 * per_sample as f64;
    match available_memory() {
        Some(free) if need > 0.8 * free => {
            use puma_mpc::io::run_files::human_bytes;
            let c = config.config();
            Err(value_error(format!(
                "a run of {} s at h = {} s would hold about {} in memory ({} samples), \
                 more than the {} available; shorten run.duration, or use the CLI, \
                 which streams a run to disk",
                config.duration(),
                c.run.h,
                human_bytes(need),
                config.n_samples(),
                human_bytes(free)
            )))
        }
        _ => Ok(()),
    }
}

/// Runs the closed loop as `puma-mpc simulate --config CONFIG --ref REF`
/// does, keeping the run in memory.
#[pyfunction]
#[pyo3(signature = (config = None, r#ref = None))]
pub fn simulate(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    r#ref: Option<&Bound<'_, PyAny>>,
) -> PyResult<Run> {
    let arg = config_arg(config)?;
    let reference = ref_arg(r#ref)?;
    let mut overrides = Overrides::default();
    let text = match reference {
        RefArg::Configured => None,
        RefArg::File(path) => {
            overrides.reference_file = Some(path.display().to_string());
            None
        }
        RefArg::Text(t) => Some(t),
    };
    let given = text.as_deref().map(|t| ReferenceText {
        csv: t.as_bytes(),
        label: REF_LABEL,
    });
    let (effective, reference) =
        resolve(arg.config, arg.origin, &overrides, given).map_err(ref_error)?;
    check_memory(&effective)?;
    let mut interrupt: Option<PyErr> = None;
    let outcome = py.detach(|| {
        let mut k = 0usize;
        let mut hook = |_: &puma_mpc::sim::SampleRecord| -> std::io::Result<()> {
            k += 1;
            if k % SIGNAL_CHECK_SAMPLES == 0 {
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    interrupt = Some(e);
                    return Err(std::io::Error::other(INTERRUPTED));
                }
            }
            Ok(())
        };
        run_in_memory(&effective, &reference, &mut hook)
    });
    let run = match outcome {
        Ok(run) => run,
        Err(e) if stopped_by_hook(&e, INTERRUPTED) => {
            return Err(interrupt.unwrap_or_else(|| simulate_error(e)))
        }
        Err(e) => return Err(ref_error(e)),
    };
    let h = run.config.config().run.h;
    let points = (0..run.record.samples.len())
        .map(|k| reference.eval(k as f64 * h))
        .collect();
    Ok(Run {
        run,
        reference: points,
        trajectory: PyOnceLock::new(),
    })
}

#[pymethods]
impl Run {
    /// `trajectory.csv` as a dict of NumPy arrays keyed by its column names
    /// (`t`, `qref1`…, `q1`…, `e1`…, `u1`…, `tau1`…, `qp_us`, `qp_iters`,
    /// `qp_active`, `qp_status`). The same dict on every access.
    #[getter]
    fn trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.trajectory.get_or_try_init(py, || {
            trajectory_dict(py, &self.run.record).map(Bound::unbind)
        })?;
        Ok(d.bind(py).clone())
    }

    /// `summary.json` as a dict (its `config` entry included; infinite
    /// values are None, as JSON has no infinity).
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        use puma_mpc::io::run_files::{end_json, summary_json};
        let mut v = summary_json(&self.run.summary, &self.run.config);
        // How the run ended, as the CLI's summary.json has it.
        let end = puma_mpc::sim::RunEnd::of_record(&self.run.record);
        if let Some(map) = v.as_object_mut() {
            map.insert(
                "end".to_string(),
                end_json(&end, self.run.config.n_samples()),
            );
        }
        json_to_py(py, &v)
    }

    /// The effective configuration as a dict (`config.toml`, as `tomllib`
    /// reads it): what `simulate(config=run.config, ...)` runs again.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        config_dict(py, &self.run.config)
    }

    /// The reference at each sample as the controller saw it: a dict of
    /// arrays `t`, `q1`…, `qd1`…, `qdd1`… (a trajectory reference's
    /// columns, so it can be passed back as `ref=`).
    #[getter]
    fn reference<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let h = self.run.config.config().run.h;
        let t: Vec<f64> = (0..self.reference.len()).map(|k| k as f64 * h).collect();
        d.set_item("t", array1(py, &t))?;
        let n = self
            .reference
            .first()
            .map_or(6, |p| ref_point_values(p)[0].len());
        for (b, stem) in ["q", "qd", "qdd"].iter().enumerate() {
            for j in 0..n {
                let col: Vec<f64> = self
                    .reference
                    .iter()
                    .map(|p| ref_point_values(p)[b][j])
                    .collect();
                d.set_item(format!("{stem}{}", j + 1), array1(py, &col))?;
            }
        }
        Ok(d)
    }

    /// The plant's true joint velocities at each sample, what the
    /// perfect-state estimator (`controller.estimator = "perfect"`)
    /// measures: a dict of arrays `t`, `qd1`…, beside `trajectory`'s `q1`…
    /// (`trajectory.csv` has no column for them). `Controller.step(...,
    /// qd=...)` replays a perfect-state run from them.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.run.record.samples;
        let d = PyDict::new(py);
        d.set_item("t", array1(py, &s.iter().map(|r| r.t).collect::<Vec<_>>()))?;
        let n = self.run.record.bounds.u_min.len();
        for j in 0..n {
            // Every simulated sample has them (`run_loop` records them).
            let col: Vec<f64> = s
                .iter()
                .map(|r| r.qd.map_or(f64::NAN, |qd| qd[j]))
                .collect();
            d.set_item(format!("qd{}", j + 1), array1(py, &col))?;
        }
        Ok(d)
    }

    /// Samples run.
    #[getter]
    fn samples(&self) -> usize {
        self.run.record.samples.len()
    }

    /// The time [s] at which the run was stopped because the loop lost the
    /// arm, or None.
    #[getter]
    fn diverged_at(&self) -> Option<f64> {
        self.run.record.diverged_at
    }

    /// Samples on which the saturation clipped a torque.
    #[getter]
    fn saturated_samples(&self) -> usize {
        self.run.saturated_samples
    }

    /// Writes the run directory `dir` as `puma-mpc simulate --out DIR`
    /// writes it (trajectory.csv, summary.json, config.toml and the
    /// figures), atomically; an existing directory is replaced only with
    /// `force=True`. Returns the directory.
    #[pyo3(signature = (dir, force = false))]
    fn save(&self, py: Python<'_>, dir: PathBuf, force: bool) -> PyResult<String> {
        let saved = py
            .detach(|| save_run(&self.run, &dir, force))
            .map_err(simulate_error)?;
        Ok(saved.display().to_string())
    }

    fn __repr__(&self) -> String {
        let c = self.run.config.config();
        let worst = self
            .run
            .summary
            .rms_error
            .iter()
            .fold(0.0_f64, |a, &b| a.max(b));
        format!(
            "Run(samples={}, h={}, outer={}, worst rms error={:.3e} rad{})",
            self.run.record.samples.len(),
            c.run.h,
            c.controller.outer,
            worst,
            match self.run.record.diverged_at {
                Some(t) => format!(", diverged at {t} s"),
                None => String::new(),
            }
        )
    }
}
