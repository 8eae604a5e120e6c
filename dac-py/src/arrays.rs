//! Checked numpy arguments: a float32, C-contiguous array of an expected
//! shape, or a `TypeError` / `ValueError` that names the argument and the
//! shape it must have.

use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// A shape as Python prints it: `(256, 17)`, `(17,)`.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a float32 array whose shape is one of `shapes` (a `0` in a
/// shape matches any length); read-only view.
pub fn f32_array<'py>(
    name: &str,
    obj: &Bound<'py, PyAny>,
    shapes: &[&[usize]],
) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    let expected = || {
        shapes
            .iter()
            .map(|s| shape_text(s).replace('0', "n"))
            .collect::<Vec<_>>()
            .join(" or ")
    };
    let untyped = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name}: expected a numpy float32 array of shape {}, got {}",
            expected(),
            obj.get_type().name().map_or("?".into(), |n| n.to_string())
        ))
    })?;
    let dtype = untyped.dtype();
    if !dtype.is_equiv_to(&numpy::dtype::<f32>(obj.py())) {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected dtype float32 (shape {}), got {}; convert with .astype(np.float32)",
            expected(),
            dtype
        )));
    }
    let shape = untyped.shape();
    let fits = |s: &&[usize]| {
        s.len() == shape.len()
            && s.iter()
                .zip(shape)
                .all(|(&want, &have)| want == 0 || want == have)
    };
    if !shapes.iter().any(fits) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {}, got {}",
            expected(),
            shape_text(shape)
        )));
    }
    if !untyped.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name}: the array must be C-contiguous; pass np.ascontiguousarray({name})"
        )));
    }
    let typed = untyped
        .cast::<PyArrayDyn<f32>>()
        .map_err(|e| PyTypeError::new_err(e.to_string()))?;
    typed
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))
}
