use super::ReadError;
use frog_core::scans::MAX_INDEX;
use std::path::Path;

/// The elements of an array as stored, widened to a lossless type.
#[derive(Debug, Clone, PartialEq)]
pub enum Elements {
    F32(Vec<f32>),
    F64(Vec<f64>),
    /// Signed integers of any width.
    Int(Vec<i64>),
    /// Unsigned integers of any width.
    UInt(Vec<u64>),
}

/// An n-dimensional array read from a file, row-major, with its stored dtype
/// name (`float32`, `uint32`, ...) kept for error messages.
#[derive(Debug, Clone, PartialEq)]
pub struct RawArray {
    pub shape: Vec<usize>,
    pub dtype: String,
    pub elements: Elements,
}

impl RawArray {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match &self.elements {
            Elements::F32(v) => v.len(),
            Elements::F64(v) => v.len(),
            Elements::Int(v) => v.len(),
            Elements::UInt(v) => v.len(),
        }
    }

    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The elements as float32; any other dtype is an error.
    pub fn into_f32(self, path: &Path, array: &str) -> Result<Vec<f32>, ReadError> {
        match self.elements {
            Elements::F32(v) => Ok(v),
            _ => Err(ReadError::WrongDtype {
                path: path.into(),
                array: array.into(),
                found: self.dtype,
                expected: "float32 (convert with .astype(numpy.float32))".into(),
            }),
        }
    }

    /// The elements as float64; any other dtype is an error.
    pub fn into_f64(self, path: &Path, array: &str) -> Result<Vec<f64>, ReadError> {
        match self.elements {
            Elements::F64(v) => Ok(v),
            _ => Err(ReadError::WrongDtype {
                path: path.into(),
                array: array.into(),
                found: self.dtype,
                expected: "float64".into(),
            }),
        }
    }

    /// The elements as non-negative integers that fit in `u32` (row indices
    /// and counts); any integer width is accepted, floats are not.
    pub fn into_index(self, path: &Path, array: &str) -> Result<Vec<u64>, ReadError> {
        let invalid = |i: usize, v: String| ReadError::InvalidValue {
            path: path.into(),
            array: array.into(),
            detail: format!("entry {i} is {v}, expected an integer in 0..={MAX_INDEX}"),
        };
        let values = match self.elements {
            Elements::UInt(v) => v,
            Elements::Int(v) => v
                .iter()
                .enumerate()
                .map(|(i, &x)| u64::try_from(x).map_err(|_| invalid(i, x.to_string())))
                .collect::<Result<_, _>>()?,
            _ => {
                return Err(ReadError::WrongDtype {
                    path: path.into(),
                    array: array.into(),
                    found: self.dtype,
                    expected: "an unsigned integer type (uint32)".into(),
                })
            }
        };
        if let Some((i, &x)) = values.iter().enumerate().find(|(_, &x)| x > MAX_INDEX) {
            return Err(invalid(i, x.to_string()));
        }
        Ok(values)
    }

    /// Checks that the array is one-dimensional with `expected_len` entries
    /// (when given).
    pub fn expect_1d(
        &self,
        path: &Path,
        array: &str,
        expected_len: Option<usize>,
    ) -> Result<(), ReadError> {
        let ok = self.shape.len() == 1 && expected_len.is_none_or(|n| self.shape[0] == n);
        if ok {
            Ok(())
        } else {
            Err(ReadError::WrongShape {
                path: path.into(),
                array: array.into(),
                found: self.shape.clone(),
                expected: match expected_len {
                    Some(n) => format!("({n},): one entry per scan"),
                    None => "a one-dimensional array".into(),
                },
            })
        }
    }
}
