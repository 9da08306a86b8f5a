//! `puma_mpc.Controller`: one sample of the `ControlLoop` that `simulate`,
//! `tune`, `bench-qp` and `run-hw` drive (estimate → outer loop →
//! computed torque).

use pyo3::prelude::*;
use pyo3::types::PyDict;

use puma_mpc::assembly::Assembly;
use puma_mpc::config::{EffectiveConfig, EstimatorKind};
use puma_mpc::control::{ControlError, ControlLoop, ControlOutput, OuterLoop};
use puma_mpc::reference::RefPoint;

use crate::config::{config_arg, config_dict, controller_config};
use crate::convert::{
    array1, control_input, floats, index_array, joint_values, joint_vector, read_vector, ref_point,
    shape_text, value_error, Finite,
};

/// The largest joint count a joint vector holds.
const MAX_JOINTS: usize = puma_mpc::robot::MAX_JOINTS;

/// The controller of a configuration, one sample at a time.
#[pyclass(module = "puma_mpc")]
pub struct Controller {
    /// In a mutex only to make the class `Sync` (a `ControlLoop` is `Send`);
    /// every use is through `&mut self` (`get_mut`, no locking) or
    /// reads the last output.
    control: std::sync::Mutex<ControlLoop>,
    config: EffectiveConfig,
    n: usize,
    perfect: bool,
    /// Reference samples after the current one that the outer loop reads
    /// (an MPC with torque limits: m − 1; 0 otherwise).
    lookahead: usize,
    /// The reference from the current sample on, as `step_with_preview`
    /// takes it; kept to reuse its allocation from step to step.
    ahead: Vec<RefPoint>,
    /// Whether `record` describes a step (false after construction and
    /// `reset`).
    stepped: bool,
}

fn control_error(e: ControlError) -> PyErr {
    match e {
        ControlError::NonFinite(_) | ControlError::VelocityRequired => value_error(e.to_string()),
        other => pyo3::exceptions::PyRuntimeError::new_err(other.to_string()),
    }
}

impl Controller {
    fn control(&mut self) -> &mut ControlLoop {
        // A poisoned lock still holds a usable loop (a panic cannot leave
        // it half-updated in a way the next step does not overwrite).
        self.control
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn with_control<R>(&self, f: impl FnOnce(&ControlLoop) -> R) -> R {
        let guard = self
            .control
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&guard)
    }
}

impl Controller {
    /// Fills `self.ahead` with `current` and the rows of `preview` that the
    /// controller reads (argument `preview`, shape (k, 3n), checked whole).
    fn read_preview(
        &mut self,
        preview: Option<&Bound<'_, PyAny>>,
        current: RefPoint,
    ) -> PyResult<()> {
        let n = self.n;
        self.ahead.clear();
        self.ahead.push(current);
        let Some(obj) = preview.filter(|v| !v.is_none()) else {
            return Ok(());
        };
        let a = floats(obj, "preview", Finite::All)?;
        let rows = match &*a.shape() {
            [k, c] if *c == 3 * n => *k,
            other => {
                return Err(value_error(format!(
                    "preview: expected shape (k, {}) (rows of q_d, qd_d, qdd_d at the samples \
                     after this one: columns q1..q{n}, qd1..qd{n}, qdd1..qdd{n}), got {}",
                    3 * n,
                    shape_text(other)
                )))
            }
        };
        let values = a.as_slice();
        for i in 0..rows.min(self.lookahead) {
            let row = &values[3 * n * i..3 * n * (i + 1)];
            self.ahead
                .push(ref_point(&row[..n], &row[n..2 * n], &row[2 * n..]));
        }
        Ok(())
    }
}

#[pymethods]
impl Controller {
    /// The controller of `config` (a TOML path, a dict of its schema, or
    /// None for the defaults), as `simulate` builds it.
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let effective = controller_config(config_arg(config)?)?;
        let c = effective.config();
        let assembly = Assembly::of(&effective);
        let control = assembly
            .control_loop()
            .map_err(|e| value_error(e.to_string()))?;
        let n = assembly.arm().dof();
        if n > MAX_JOINTS {
            return Err(value_error(format!(
                "the controller drives at most {MAX_JOINTS} joints, the arm has {n}"
            )));
        }
        // As `simulate` gives it (`ClosedLoop::preview`): the reference
        // over the MPC's moves, which its torque rows read, from d samples
        // ahead under an input delay d, whose feed-forward reads row d.
        let lookahead = match control.outer() {
            OuterLoop::Mpc(mpc) => {
                let d = mpc.settings().input_delay;
                match mpc.torque_constraints() {
                    Some(_) => mpc.settings().tuning.m.max(1) - 1 + d,
                    None => d,
                }
            }
            _ => 0,
        };
        Ok(Controller {
            lookahead,
            ahead: Vec::with_capacity(lookahead + 1),
            perfect: c.controller.estimator == EstimatorKind::Perfect,
            control: std::sync::Mutex::new(control),
            config: effective,
            n,
            stepped: false,
        })
    }

    /// One sample: the measured joint angles `q`, the reference
    /// (`qref`, `qdref`, `qddref`) at this sample and, for the perfect-state
    /// estimator, the measured velocities `qd`; each of shape (n,). Returns
    /// the torque command τ [N·m] (before any saturation, which the plant
    /// applies in `simulate`).
    ///
    /// `preview` is the reference after this sample, shape (k, 3n): row i
    /// is (q_d, q̇_d, q̈_d) at sample k+1+i, the columns `q1..qn, qd1..qdn,
    /// qdd1..qddn` (`Run.reference`'s without `t`). An MPC with torque
    /// limits bounds the torque along it over its moves, as `simulate`
    /// does: it reads the first `lookahead` rows, holds the last row of a
    /// shorter preview (the end of a run), and without one holds the
    /// current reference. Other outer loops ignore it.
    #[pyo3(signature = (q, qref, qdref, qddref, qd = None, *, preview = None))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qref: &Bound<'py, PyAny>,
        qdref: &Bound<'py, PyAny>,
        qddref: &Bound<'py, PyAny>,
        qd: Option<&Bound<'py, PyAny>>,
        preview: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = self.n;
        let mut buf = [[0.0; MAX_JOINTS]; 5];
        read_vector(q, "q", &mut buf[0][..n])?;
        read_vector(qref, "qref", &mut buf[1][..n])?;
        read_vector(qdref, "qdref", &mut buf[2][..n])?;
        read_vector(qddref, "qddref", &mut buf[3][..n])?;
        let qd = match qd.filter(|v| !v.is_none()) {
            Some(v) => {
                read_vector(v, "qd", &mut buf[4][..n])?;
                Some(joint_vector(&buf[4][..n]))
            }
            None if self.perfect => {
                return Err(value_error(
                    "qd: the perfect-state estimator (controller.estimator = \"perfect\") needs the measured joint velocities",
                ))
            }
            None => None,
        };
        let q = joint_vector(&buf[0][..n]);
        let reference = ref_point(&buf[1][..n], &buf[2][..n], &buf[3][..n]);
        self.read_preview(preview, reference)?;
        let ahead = std::mem::take(&mut self.ahead);
        let input = control_input(&q, qd.as_ref(), &ahead[0]);
        // Not detached: a step takes microseconds, about what releasing and
        // re-acquiring the interpreter costs (measured: examples/python/
        // benchmark.py); `simulate` releases it for whole runs.
        let result = self
            .control()
            .step_with_preview(&input, &ahead)
            .map(|o| o.tau);
        self.ahead = ahead;
        let tau = result.map_err(control_error)?;
        self.stepped = true;
        Ok(array1(py, joint_values(&tau)))
    }

    /// The last sample: `u` (the outer loop's output [rad/s²]), `tau`,
    /// `qp_status` (None without a QP), `qp_iters`, `qp_active`,
    /// `qp_active_rows` and `qp_multipliers` (the QP's active set),
    /// `qp_us` (solve time), `step_us` (the whole step), `fallback`,
    /// `slack`, `torque_active`, as `trajectory.csv` names them. None
    /// before the first step.
    #[getter]
    fn record<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        if !self.stepped {
            return Ok(None);
        }
        let d = PyDict::new(py);
        self.with_control(|control| -> PyResult<()> {
            let out: &ControlOutput = control.last_output();
            d.set_item("u", array1(py, joint_values(&out.u)))?;
            d.set_item("tau", array1(py, joint_values(&out.tau)))?;
            let qp = out.qp;
            d.set_item("qp_status", qp.map(|i| i.status.as_str()))?;
            d.set_item("qp_iters", qp.map_or(0, |i| i.iterations))?;
            d.set_item("qp_active", qp.map_or(0, |i| i.n_active))?;
            let (rows, multipliers): (&[usize], &[f64]) = match control.outer() {
                OuterLoop::Mpc(m) if qp.is_some() => m.last_active_set(),
                _ => (&[], &[]),
            };
            d.set_item("qp_active_rows", index_array(py, rows))?;
            d.set_item("qp_multipliers", array1(py, multipliers))?;
            d.set_item(
                "qp_us",
                qp.map_or(0.0, |i| i.solve_time.as_secs_f64() * 1e6),
            )?;
            d.set_item("step_us", out.step_time.as_secs_f64() * 1e6)?;
            d.set_item("fallback", qp.is_some_and(|i| i.fallback))?;
            d.set_item("slack", qp.map_or(0.0, |i| i.slack_max))?;
            d.set_item("torque_active", qp.map_or(0, |i| i.n_active_torque))?;
            Ok(())
        })?;
        Ok(Some(d))
    }

    /// Back to the state after construction (u(k−1) = 0, the estimator
    /// started again from the next measurement, the QP cold).
    fn reset(&mut self) {
        self.control().reset();
        self.stepped = false;
    }

    /// Rows of `step`'s `preview` that this controller reads: m − 1 + d for
    /// an MPC with torque limits (`[torque] enabled`) and an input delay of
    /// d samples (`controller.input_delay`, 0 by default), d for an MPC
    /// without torque limits, 0 for any other.
    #[getter]
    fn lookahead(&self) -> usize {
        self.lookahead
    }

    /// The sample period h [s].
    #[getter]
    fn h(&self) -> f64 {
        self.config.config().run.h
    }

    /// The number of joints n.
    #[getter]
    fn n(&self) -> usize {
        self.n
    }

    /// The effective configuration as a dict.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        config_dict(py, &self.config)
    }

    fn __repr__(&self) -> String {
        let c = self.config.config();
        format!(
            "Controller(outer={}, h={}, n={})",
            c.controller.outer, c.run.h, self.n
        )
    }
}
