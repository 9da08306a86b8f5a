//! `puma_mpc.Robot`: the arm's dynamics and kinematics, one result per row
//! (what `puma-mpc dynamics` computes along a trajectory CSV).

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyString};
use rayon::prelude::*;

use puma_mpc::config::RobotConfig;
use puma_mpc::robot::{Arm, DynamicsOptions, Friction};

use crate::convert::{array, floats, joint_rows, pose_values, value_error, Finite, RowShape};
use crate::errors::config_error;

/// Rows from which a batch is computed with the interpreter released.
const DETACH_ROWS: usize = 32;

/// Rows from which a batch is spread over rayon's threads (one per core).
const PARALLEL_ROWS: usize = 2048;

/// An arm: the built-in PUMA 560 or a URDF's chain.
#[pyclass(module = "puma_mpc", frozen)]
pub struct Robot {
    arm: Arm,
}

/// `friction=`: `"full"` (default), `"viscous"` or `"none"`, as the CLI's
/// `--friction`.
fn friction_arg(friction: Option<&Bound<'_, PyAny>>) -> PyResult<Friction> {
    let Some(f) = friction.filter(|f| !f.is_none()) else {
        return Ok(Friction::Full);
    };
    match f.extract::<String>().as_deref() {
        Ok("full") => Ok(Friction::Full),
        Ok("viscous") => Ok(Friction::Viscous),
        Ok("none") => Ok(Friction::None),
        _ => Err(value_error(format!(
            "friction: expected 'full', 'viscous' or 'none', got {}",
            f.repr().map(|r| r.to_string()).unwrap_or_default()
        ))),
    }
}

/// `armature=`/`gravity=`: a bool, or `"on"`/`"off"` as the CLI flags.
fn on_off(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    if obj.is_instance_of::<PyBool>() {
        return obj.extract();
    }
    match obj.extract::<String>().as_deref() {
        Ok("on") => Ok(true),
        Ok("off") => Ok(false),
        _ => Err(value_error(format!(
            "{name}: expected True/False or 'on'/'off', got {}",
            obj.repr().map(|r| r.to_string()).unwrap_or_default()
        ))),
    }
}

fn options(
    friction: Option<&Bound<'_, PyAny>>,
    armature: Option<&Bound<'_, PyAny>>,
    gravity: Option<&Bound<'_, PyAny>>,
) -> PyResult<DynamicsOptions> {
    let flag = |v: Option<&Bound<'_, PyAny>>, name| match v.filter(|v| !v.is_none()) {
        Some(v) => on_off(v, name),
        None => Ok(true),
    };
    Ok(DynamicsOptions {
        friction: friction_arg(friction)?,
        armature: flag(armature, "armature")?,
        gravity: flag(gravity, "gravity")?,
    })
}

impl Robot {
    /// Computes `f(row inputs, row output)` for every row of the inputs
    /// (each (n,) or (k, n); a single row is used for every row of the
    /// others), each output row of shape `out`.
    fn rows<'py, F>(
        &self,
        py: Python<'py>,
        inputs: &[(&Bound<'py, PyAny>, &str)],
        out: &[usize],
        f: F,
    ) -> PyResult<Bound<'py, PyAny>>
    where
        F: Fn(&Arm, &[&[f64]], &mut [f64]) + Sync,
    {
        debug_assert!(inputs.len() <= 3);
        let n = self.arm.dof();
        let arrays = inputs
            .iter()
            .map(|(obj, name)| floats(obj, name, Finite::All))
            .collect::<PyResult<Vec<_>>>()?;
        let mut shapes: Vec<RowShape> = Vec::with_capacity(inputs.len());
        for (a, (_, name)) in arrays.iter().zip(inputs) {
            shapes.push(joint_rows(a, name, n)?);
        }
        let batched = shapes.iter().any(|s| s.batched);
        let mut k = 1;
        let mut first: Option<&str> = None;
        for (s, (_, name)) in shapes.iter().zip(inputs) {
            if s.batched {
                match first {
                    None => {
                        k = s.rows;
                        first = Some(name);
                    }
                    Some(other) if s.rows != k => {
                        return Err(value_error(format!(
                            "{name}: {} rows, but {other} has {k}",
                            s.rows
                        )))
                    }
                    Some(_) => {}
                }
            }
        }
        let per: usize = out.iter().product();
        let slices: Vec<(&[f64], bool)> = arrays
            .iter()
            .zip(&shapes)
            .map(|(a, s)| (a.as_slice(), s.batched))
            .collect();
        let mut result = vec![0.0; k * per];
        let arm = &self.arm;
        let one = |r: usize, chunk: &mut [f64]| {
            let mut row: [&[f64]; 3] = [&[]; 3];
            for (slot, (s, b)) in row.iter_mut().zip(&slices) {
                *slot = if *b { &s[r * n..(r + 1) * n] } else { &s[..n] };
            }
            f(arm, &row[..slices.len()], chunk);
        };
        let chunk = per.max(1);
        if k >= PARALLEL_ROWS {
            // Rows are independent: both halves of a 2-core machine, the
            // same numbers as one row at a time.
            py.detach(|| {
                result
                    .par_chunks_mut(chunk)
                    .enumerate()
                    .for_each(|(r, c)| one(r, c))
            });
        } else if k >= DETACH_ROWS {
            py.detach(|| {
                result
                    .chunks_mut(chunk)
                    .enumerate()
                    .for_each(|(r, c)| one(r, c))
            });
        } else {
            result
                .chunks_mut(chunk)
                .enumerate()
                .for_each(|(r, c)| one(r, c));
        }
        let mut shape = Vec::with_capacity(out.len() + 1);
        if batched {
            shape.push(k);
        }
        shape.extend_from_slice(out);
        array(py, result, &shape)
    }
}

#[pymethods]
impl Robot {
    /// `model`: `"puma560"` (built in) or a URDF file; `tip`: with a URDF,
    /// the link that ends the chain (default: the end of the longest chain
    /// of movable joints). As `--robot`/`--tip` of the CLI.
    #[new]
    #[pyo3(signature = (model = None, tip = None))]
    fn new(model: Option<&Bound<'_, PyAny>>, tip: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let text = |obj: Option<&Bound<'_, PyAny>>, name: &str| -> PyResult<Option<String>> {
            match obj.filter(|o| !o.is_none()) {
                None => Ok(None),
                Some(o) if o.is_instance_of::<PyString>() || o.hasattr("__fspath__")? => {
                    let p: std::path::PathBuf = o.extract()?;
                    Ok(Some(p.display().to_string()))
                }
                Some(o) => Err(value_error(format!(
                    "{name}: expected a string, got {}",
                    o.repr().map(|r| r.to_string()).unwrap_or_default()
                ))),
            }
        };
        let model = text(model, "model")?.unwrap_or_else(|| "puma560".into());
        let tip = text(tip, "tip")?;
        let rc = RobotConfig {
            urdf: (model != "puma560").then_some(model),
            tip,
            ..RobotConfig::default()
        };
        let (arm, _) = puma_mpc::config::robot::load(&rc, "command line").map_err(config_error)?;
        Ok(Robot { arm })
    }

    /// The number of joints n.
    #[getter]
    fn n(&self) -> usize {
        self.arm.dof()
    }

    /// `puma560`, or the URDF's robot name.
    #[getter]
    fn name(&self) -> &str {
        self.arm.name()
    }

    /// Joint position limits, shape (n, 2): lower, upper.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.arm.dof();
        let v: Vec<f64> = (0..n).flat_map(|j| self.arm.limit(j)).collect();
        array(py, v, &[n, 2])
    }

    /// Inverse dynamics τ(q, q̇, q̈) [N·m], shape (n,) or (k, n): `puma-mpc
    /// dynamics --quantity torque` with `--friction`, `--armature`,
    /// `--gravity`.
    #[pyo3(signature = (q, qd, qdd, *, friction = None, armature = None, gravity = None))]
    #[allow(clippy::too_many_arguments)]
    fn rne<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        friction: Option<&Bound<'py, PyAny>>,
        armature: Option<&Bound<'py, PyAny>>,
        gravity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let opts = options(friction, armature, gravity)?;
        let n = self.arm.dof();
        self.rows(
            py,
            &[(q, "q"), (qd, "qd"), (qdd, "qdd")],
            &[n],
            |arm, x, out| arm.rne_into(x[0], x[1], x[2], &opts, out),
        )
    }

    /// The joint-space inertia M(q) [kg·m²], shape (n, n) or (k, n, n);
    /// `armature`: the motor armature G²Jm on the diagonal.
    #[pyo3(signature = (q, *, armature = None))]
    fn inertia<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        armature: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let armature = options(None, armature, None)?.armature;
        let n = self.arm.dof();
        self.rows(py, &[(q, "q")], &[n, n], |arm, x, out| {
            arm.inertia_into(x[0], armature, out)
        })
    }

    /// The gravity load g(q) [N·m], shape (n,) or (k, n).
    fn gravity<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.arm.dof();
        self.rows(py, &[(q, "q")], &[n], |arm, x, out| {
            arm.gravity_into(x[0], out)
        })
    }

    /// Forward dynamics q̈(q, q̇, τ) [rad/s²], shape (n,) or (k, n), with
    /// the same options as `rne`.
    #[pyo3(signature = (q, qd, tau, *, friction = None, armature = None, gravity = None))]
    #[allow(clippy::too_many_arguments)]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        friction: Option<&Bound<'py, PyAny>>,
        armature: Option<&Bound<'py, PyAny>>,
        gravity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let opts = options(friction, armature, gravity)?;
        let n = self.arm.dof();
        self.rows(
            py,
            &[(q, "q"), (qd, "qd"), (tau, "tau")],
            &[n],
            |arm, x, out| arm.forward_dynamics_into(x[0], x[1], x[2], &opts, out),
        )
    }

    /// The tip's pose, homogeneous 4×4, shape (4, 4) or (k, 4, 4).
    fn fkine<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, &[(q, "q")], &[4, 4], |arm, x, out| {
            out.copy_from_slice(&pose_values(&arm.fkine_slice(x[0])))
        })
    }

    fn __repr__(&self) -> String {
        format!("Robot({:?}, n={})", self.arm.name(), self.arm.dof())
    }
}
