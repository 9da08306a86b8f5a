//! NumPy `.npy` files of f64 arrays (C order), for exporting QP sequences to
//! other solvers and reading them back.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use npyz::WriterBuilder;

/// An n-dimensional f64 array as stored in a `.npy` file: its shape and its
/// elements in C (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Dimensions, outermost first.
    pub shape: Vec<u64>,
    /// Elements, last index fastest.
    pub data: Vec<f64>,
}

/// Writes `data` (C order) with `shape` to `path`.
pub fn write_f64(path: &Path, shape: &[u64], data: &[f64]) -> std::io::Result<()> {
    let expected: u64 = shape.iter().product();
    if expected != data.len() as u64 {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{}: shape {shape:?} holds {expected} elements, got {}",
                path.display(),
                data.len()
            ),
        ));
    }
    let file = BufWriter::new(File::create(path)?);
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(file)
        .begin_nd()?;
    writer.extend(data.iter().copied())?;
    writer.finish()
}

/// Reads an f64 `.npy` file (C or Fortran order; returned in C order).
pub fn read_f64(path: &Path) -> std::io::Result<NpyArray> {
    let npy = npyz::NpyFile::new(BufReader::new(File::open(path)?))?;
    let shape = npy.shape().to_vec();
    let order = npy.order();
    let raw: Vec<f64> = npy.into_vec()?;
    let data = if order == npyz::Order::Fortran && shape.len() == 2 {
        let (r, c) = (shape[0] as usize, shape[1] as usize);
        let mut out = vec![0.0; raw.len()];
        for i in 0..r {
            for j in 0..c {
                out[i * c + j] = raw[j * r + i];
            }
        }
        out
    } else {
        raw
    };
    Ok(NpyArray { shape, data })
}
