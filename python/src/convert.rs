//! The one place where Python values and NumPy arrays become the library's
//! types, and back. Everything else in the bindings works on `&[f64]`
//! slices, `FloatArray`s and the adapters here; when the library's joint
//! vectors change type (`JointVector` today), only the adapters of the
//! "library types" section below change.
//!
//! Inputs: any array-like of real numbers (NumPy arrays of any real dtype,
//! lists, scalars) is read as float64; an aligned, C-contiguous float64
//! array of the machine's byte order is read in place, without a copy, and
//! anything else (unaligned, byte-swapped, strided, other dtypes) is copied
//! first: never read through a misaligned pointer, never replaced by an
//! empty slice. Shapes are checked where they are
//! interpreted ([`joint_rows`], [`matrix`]) and every value is checked
//! finite ([`Finite`]), each error a one-line `ValueError` naming the
//! argument.

use std::borrow::Cow;

use nalgebra::Matrix4;
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use puma_mpc::control::ControlInput;
use puma_mpc::io::run_files::trajectory_columns;
use puma_mpc::reference::RefPoint;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::RunRecord;

// ---- arrays in -----------------------------------------------------------

/// Which non-finite values an input may hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Finite {
    /// None: every value finite.
    All,
    /// `+inf` allowed (an absent upper bound), NaN and `-inf` refused.
    OrPlusInf,
    /// Either infinity allowed, NaN refused: `solve_qp`'s bounds, where
    /// the other sign is a bound no point meets (qpsolvers: no solution).
    NotNan,
}

/// A float64 array read from an array-like: in place when it already is an
/// aligned C-contiguous float64 array of the machine's byte order, else a
/// converted copy.
pub enum FloatArray<'py> {
    /// The caller's array, borrowed read-only (aligned and C-contiguous,
    /// checked when it was read).
    Borrowed {
        /// The borrow, which keeps the array alive and registered.
        _guard: PyReadonlyArrayDyn<'py, f64>,
        /// Its values, taken when it was read (the shape and flags of a
        /// NumPy array can be changed from Python afterwards; its buffer
        /// stays while the borrow holds a reference).
        data: *const f64,
        /// Their count.
        len: usize,
        /// The shape when it was read.
        shape: Vec<usize>,
    },
    /// A copy (other dtype or byte order, list, non-contiguous or
    /// unaligned array).
    Owned {
        /// The values, C order.
        data: Vec<f64>,
        /// The shape.
        shape: Vec<usize>,
    },
}

impl FloatArray<'_> {
    /// The values, C order: as many as the shape has.
    pub fn as_slice(&self) -> &[f64] {
        match self {
            // SAFETY: `data` and `len` came from `as_slice` on the array
            // (aligned, contiguous, `len` values), whose buffer the borrow
            // keeps alive; no Rust code writes to it while it is borrowed.
            FloatArray::Borrowed { data, len, .. } => unsafe {
                std::slice::from_raw_parts(*data, *len)
            },
            FloatArray::Owned { data, .. } => data,
        }
    }

    /// The shape.
    pub fn shape(&self) -> Cow<'_, [usize]> {
        match self {
            FloatArray::Borrowed { shape, .. } | FloatArray::Owned { shape, .. } => {
                Cow::Borrowed(shape)
            }
        }
    }
}

/// A `ValueError` with `message`.
pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

fn numpy_module(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || py.import("numpy").map(Bound::unbind))
        .map(|m| m.bind(py))
}

/// `(3, 4)`-style shape text.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reads `obj` (argument `name`) as a float64 array and checks its values.
pub fn floats<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    finite: Finite,
) -> PyResult<FloatArray<'py>> {
    // A native float64 array is read as it is when aligned (borrowed when
    // also C-contiguous, else copied element by element); an unaligned one
    // (`np.frombuffer(b, 'f8', offset=1)`) cannot be read through a Rust
    // reference at all and is copied by NumPy below, as is every other
    // dtype, byte order and array-like.
    let typed = obj
        .cast::<PyArrayDyn<f64>>()
        .ok()
        .filter(|a| a.is_aligned());
    let array = if let Some(a) = typed {
        let ro = a
            .try_readonly()
            .map_err(|e| value_error(format!("{name}: {e}")))?;
        let shape = ro.shape().to_vec();
        // SAFETY: the slice is used only to take its pointer and length.
        let whole = unsafe { a.as_slice() }
            .ok()
            .filter(|s| s.len() == shape.iter().product::<usize>())
            .map(|s| (s.as_ptr(), s.len()));
        match whole {
            Some((data, len)) if ro.is_c_contiguous() => FloatArray::Borrowed {
                _guard: ro,
                data,
                len,
                shape,
            },
            _ => FloatArray::Owned {
                data: ro.as_array().iter().copied().collect(),
                shape,
            },
        }
    } else {
        let py = obj.py();
        let np = numpy_module(py)?;
        // SciPy sparse matrices (qpsolvers' convention allows them): dense.
        let dense;
        let obj = if obj.hasattr("toarray")? && !obj.is_instance_of::<PyUntypedArray>() {
            dense = obj
                .call_method0("toarray")
                .map_err(|e| value_error(format!("{name}: {e}")))?;
            &dense
        } else {
            obj
        };
        let any = np
            .call_method1("asarray", (obj,))
            .map_err(|e| value_error(format!("{name}: not an array of numbers ({e})")))?;
        let untyped = any
            .cast::<PyUntypedArray>()
            .map_err(|_| value_error(format!("{name}: not an array of numbers")))?;
        let dtype = untyped.dtype();
        // Integers and floats; not booleans, complex numbers, strings or
        // objects.
        if !matches!(dtype.kind(), b'i' | b'u' | b'f') {
            let text = dtype
                .str()
                .map(|s| s.to_string())
                .unwrap_or_else(|_| "?".into());
            return Err(value_error(format!(
                "{name}: expected real numbers, got an array of dtype {text}"
            )));
        }
        let converted = untyped
            .call_method1("astype", ("float64",))
            .map_err(|e| value_error(format!("{name}: {e}")))?;
        let a = converted
            .cast::<PyArrayDyn<f64>>()
            .map_err(|_| value_error(format!("{name}: not an array of numbers")))?;
        let ro = a
            .try_readonly()
            .map_err(|e| value_error(format!("{name}: {e}")))?;
        FloatArray::Owned {
            data: ro.as_array().iter().copied().collect(),
            shape: ro.shape().to_vec(),
        }
    };
    check_finite(array.as_slice(), &array.shape(), name, finite)?;
    Ok(array)
}

/// An error naming the first value of `data` (shape `shape`) that
/// `finite` refuses.
pub fn check_finite(data: &[f64], shape: &[usize], name: &str, finite: Finite) -> PyResult<()> {
    let bad = |v: f64| match finite {
        Finite::All => !v.is_finite(),
        Finite::OrPlusInf => v.is_nan() || v == f64::NEG_INFINITY,
        Finite::NotNan => v.is_nan(),
    };
    // The common case first, branch-free in eight lanes of 1.0 (kept) or
    // 0.0 (a refused value seen), which vectorises: the QP's right-hand
    // sides have thousands of rows, and a fold of booleans compiles to a
    // branch per value.
    fn all_of(data: &[f64], ok: impl Fn(f64) -> bool) -> bool {
        let mut lanes = [1.0f64; 8];
        let mut blocks = data.chunks_exact(8);
        for block in &mut blocks {
            for (lane, &v) in lanes.iter_mut().zip(block) {
                *lane *= if ok(v) { 1.0 } else { 0.0 };
            }
        }
        lanes.iter().all(|&l| l == 1.0) && blocks.remainder().iter().all(|&v| ok(v))
    }
    let ok = match finite {
        Finite::All => all_of(data, |v| v.abs() < f64::INFINITY),
        Finite::OrPlusInf => all_of(data, |v| v > f64::NEG_INFINITY),
        Finite::NotNan => all_of(data, |v| !v.is_nan()),
    };
    if ok {
        return Ok(());
    }
    if let Some(i) = data.iter().position(|&v| bad(v)) {
        // The multi-index of flat index i.
        let mut index = vec![0; shape.len()];
        let mut rest = i;
        for (d, &s) in shape.iter().enumerate().rev() {
            if s > 0 {
                index[d] = rest % s;
                rest /= s;
            }
        }
        let at = index
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let what = match finite {
            Finite::All => "values must be finite",
            Finite::OrPlusInf => "values must be finite or +inf",
            Finite::NotNan => "values must not be NaN",
        };
        return Err(value_error(format!(
            "{name}: element [{at}] is {}; {what}",
            data[i]
        )));
    }
    Ok(())
}

/// Reads a 1-D array-like of exactly `out.len()` finite values (argument
/// `name`) into `out`: the per-sample path (`Controller.step`), which reads
/// a float64 array without borrow bookkeeping or allocation.
pub fn read_vector(obj: &Bound<'_, PyAny>, name: &str, out: &mut [f64]) -> PyResult<()> {
    // SAFETY: the values are copied out at once, with the interpreter
    // attached.
    if let Some(s) = unsafe { contiguous_vector(obj, out.len()) } {
        out.copy_from_slice(s);
        return check_finite(out, &[out.len()], name, Finite::All);
    }
    let f = floats(obj, name, Finite::All)?;
    out.copy_from_slice(vector(&f, name, out.len())?);
    Ok(())
}

/// `obj`'s values in place when it is a 1-D C-contiguous float64 array of
/// `n` values, without rust-numpy's borrow bookkeeping (which costs more
/// than reading a QP's right-hand side); `None` otherwise.
///
/// # Safety
/// The slice may be used only while the interpreter stays attached and no
/// Python code runs (nothing can then write to or free the array): the
/// caller must not detach, or call into Python, while holding it.
pub unsafe fn contiguous_vector<'a>(obj: &'a Bound<'_, PyAny>, n: usize) -> Option<&'a [f64]> {
    let a = obj.cast::<PyArrayDyn<f64>>().ok()?;
    if a.ndim() != 1 || a.len() != n || !a.is_c_contiguous() {
        return None;
    }
    // SAFETY: as the caller promises (see above).
    unsafe { a.as_slice() }.ok()
}

/// Rows of n values: shape (n,) is one row (`batched` false), (k, n) is k.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowShape {
    /// Rows k.
    pub rows: usize,
    /// Whether the input was 2-D.
    pub batched: bool,
}

/// The row shape of `a` (argument `name`) as rows of `n` values.
pub fn joint_rows(a: &FloatArray<'_>, name: &str, n: usize) -> PyResult<RowShape> {
    match &*a.shape() {
        [m] if *m == n => Ok(RowShape {
            rows: 1,
            batched: false,
        }),
        [k, m] if *m == n => Ok(RowShape {
            rows: *k,
            batched: true,
        }),
        other => Err(value_error(format!(
            "{name}: expected shape ({n},) or (k, {n}), got {}",
            shape_text(other)
        ))),
    }
}

/// The (rows, cols) of a 2-D `a` (argument `name`), `cols` checked when
/// given.
pub fn matrix(a: &FloatArray<'_>, name: &str, cols: Option<usize>) -> PyResult<(usize, usize)> {
    match (&*a.shape(), cols) {
        ([r, c], None) => Ok((*r, *c)),
        ([r, c], Some(n)) if *c == n => Ok((*r, *c)),
        (other, None) => Err(value_error(format!(
            "{name}: expected a 2-D array, got shape {}",
            shape_text(other)
        ))),
        (other, Some(n)) => Err(value_error(format!(
            "{name}: expected shape (rows, {n}), got {}",
            shape_text(other)
        ))),
    }
}

/// A 1-D `a` of length `n` (argument `name`).
pub fn vector<'a>(a: &'a FloatArray<'_>, name: &str, n: usize) -> PyResult<&'a [f64]> {
    match &*a.shape() {
        [m] if *m == n => Ok(a.as_slice()),
        other => Err(value_error(format!(
            "{name}: expected shape ({n},), got {}",
            shape_text(other)
        ))),
    }
}

// ---- arrays out ----------------------------------------------------------

/// A new float64 array of `shape` holding `data` (C order).
pub fn array<'py>(py: Python<'py>, data: Vec<f64>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    if shape.len() == 1 {
        return Ok(flat.into_any());
    }
    Ok(flat.reshape(shape)?.into_any())
}

/// A new 1-D float64 array copied from `data`.
pub fn array1<'py>(py: Python<'py>, data: &[f64]) -> Bound<'py, PyAny> {
    PyArray1::from_slice(py, data).into_any()
}

/// A new 1-D int64 array of `data`.
pub fn index_array<'py>(py: Python<'py>, data: &[usize]) -> Bound<'py, PyAny> {
    let v: Vec<i64> = data.iter().map(|&r| r as i64).collect();
    PyArray1::from_vec(py, v).into_any()
}

// ---- library types -------------------------------------------------------
//
// The joint vectors of the controller, the plant and the reference. Only
// these adapters know their type.

/// A joint vector from n values (n ≤ [`JointVector::CAPACITY`], which the
/// caller has checked against the arm).
pub fn joint_vector(values: &[f64]) -> JointVector {
    JointVector::from_slice(values)
}

/// A joint vector's values.
pub fn joint_values(v: &JointVector) -> &[f64] {
    v.as_slice()
}

/// The reference at one sample from its three joint vectors.
pub fn ref_point(q: &[f64], qd: &[f64], qdd: &[f64]) -> RefPoint {
    RefPoint {
        q: joint_vector(q),
        qd: joint_vector(qd),
        qdd: joint_vector(qdd),
    }
}

/// The values of a reference point, (q, q̇, q̈).
pub fn ref_point_values(r: &RefPoint) -> [&[f64]; 3] {
    [
        joint_values(&r.q),
        joint_values(&r.qd),
        joint_values(&r.qdd),
    ]
}

/// One sample's controller input.
pub fn control_input<'a>(
    q: &'a JointVector,
    qd: Option<&'a JointVector>,
    reference: &'a RefPoint,
) -> ControlInput<'a> {
    ControlInput { q, qd, reference }
}

/// A 4×4 pose, row-major.
pub fn pose_values(t: &Matrix4<f64>) -> [f64; 16] {
    // nalgebra stores column-major.
    std::array::from_fn(|k| t[(k / 4, k % 4)])
}

/// A dense matrix from row-major values.
pub fn faer_matrix(rows: usize, cols: usize, data: &[f64]) -> faer::Mat<f64> {
    faer::Mat::from_fn(rows, cols, |i, j| data[i * cols + j])
}

/// `trajectory.csv`'s columns of `record`, by name, as NumPy arrays: floats
/// for the numbers, int64 for `qp_iters` and `qp_active`, str for
/// `qp_status`.
pub fn trajectory_dict<'py>(py: Python<'py>, record: &RunRecord) -> PyResult<Bound<'py, PyDict>> {
    let s = &record.samples;
    let n = record.bounds.u_min.len();
    let names = trajectory_columns(n);
    let dict = PyDict::new(py);
    let mut name = names.iter();
    let mut put = |value: Bound<'py, PyAny>| -> PyResult<()> {
        let key = name.next().map(String::as_str).unwrap_or("?");
        dict.set_item(key, value)
    };
    put(array1(py, &s.iter().map(|r| r.t).collect::<Vec<_>>()))?;
    type Block = fn(&puma_mpc::sim::SampleRecord) -> &[f64];
    let blocks: [Block; 5] = [|r| &r.q_ref, |r| &r.q, |r| &r.e, |r| &r.u, |r| &r.tau];
    for block in blocks {
        let width = s.first().map_or(n, |r| block(r).len());
        for j in 0..width {
            put(array1(
                py,
                &s.iter().map(|r| block(r)[j]).collect::<Vec<_>>(),
            ))?;
        }
    }
    put(array1(py, &s.iter().map(|r| r.qp_us).collect::<Vec<_>>()))?;
    let ints = |f: fn(&puma_mpc::sim::SampleRecord) -> u32| {
        PyArray1::from_vec(py, s.iter().map(|r| i64::from(f(r))).collect::<Vec<_>>()).into_any()
    };
    put(ints(|r| r.qp_iters))?;
    put(ints(|r| r.qp_active))?;
    let status: Vec<&str> = s
        .iter()
        .map(|r| r.qp_status.map_or("none", |st| st.as_str()))
        .collect();
    let np = numpy_module(py)?;
    put(np.call_method1("array", (PyList::new(py, status)?, "U"))?)?;
    Ok(dict)
}

// ---- configuration and summary values ------------------------------------

/// A Python value (dict, list, str, number, bool) as a TOML value; `path`
/// names it in errors. `None` values in a dict are left out (the field
/// takes its default).
pub fn toml_value(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<Option<toml::Value>> {
    if obj.is_none() {
        return Ok(None);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Some(toml::Value::Boolean(obj.extract::<bool>()?)));
    }
    if obj.is_instance_of::<PyInt>() {
        let v: i64 = obj
            .extract()
            .map_err(|_| value_error(format!("config: `{path}`: integer out of range")))?;
        return Ok(Some(toml::Value::Integer(v)));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Some(toml::Value::Float(obj.extract::<f64>()?)));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Some(toml::Value::String(obj.extract::<String>()?)));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                value_error(format!("config: `{path}`: keys must be strings, got {k}"))
            })?;
            let sub = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            if let Some(value) = toml_value(&v, &sub)? {
                table.insert(key, value);
            }
        }
        return Ok(Some(toml::Value::Table(table)));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, v) in obj.try_iter()?.enumerate() {
            let sub = format!("{path}[{i}]");
            match toml_value(&v?, &sub)? {
                Some(value) => items.push(value),
                None => return Err(value_error(format!("config: `{sub}` is None"))),
            }
        }
        return Ok(Some(toml::Value::Array(items)));
    }
    // NumPy arrays and scalars: their Python values.
    if obj.hasattr("tolist")? {
        return toml_value(&obj.call_method0("tolist")?, path);
    }
    Err(value_error(format!(
        "config: `{path}`: cannot be written in TOML (a {})",
        obj.get_type().name()?
    )))
}

/// A TOML value as a Python value (tables as dicts).
pub fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => PyString::new(py, s).into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => PyFloat::new(py, *f).into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => PyString::new(py, &d.to_string()).into_any(),
        toml::Value::Array(a) => {
            let list = PyList::empty(py);
            for x in a {
                list.append(toml_to_py(py, x)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(t) => {
            let dict = PyDict::new(py);
            for (k, x) in t {
                dict.set_item(k, toml_to_py(py, x)?)?;
            }
            dict.into_any()
        }
    })
}

/// A JSON value as a Python value (as `json.loads` gives it).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        serde_json::Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any()
            }
        }
        serde_json::Value::String(s) => PyString::new(py, s).into_any(),
        serde_json::Value::Array(a) => {
            let list = PyList::empty(py);
            for x in a {
                list.append(json_to_py(py, x)?)?;
            }
            list.into_any()
        }
        serde_json::Value::Object(o) => {
            let dict = PyDict::new(py);
            for (k, x) in o {
                dict.set_item(k, json_to_py(py, x)?)?;
            }
            dict.into_any()
        }
    })
}

/// A reference given as an array with its column names, as the text of a
/// reference CSV: numbers in Rust's shortest round-trip form, so the
/// library reads back exactly the array's values.
pub fn reference_csv(data: &[f64], rows: usize, names: &[String]) -> String {
    let cols = names.len();
    let mut text = names.join(",");
    text.push('\n');
    for r in 0..rows {
        for c in 0..cols {
            if c > 0 {
                text.push(',');
            }
            text.push_str(&format!("{}", data[r * cols + c]));
        }
        text.push('\n');
    }
    text
}
