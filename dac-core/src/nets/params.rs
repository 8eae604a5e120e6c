//! Parameters as checkpoint entries: [`export_params`] writes them in the
//! canonical layout, [`import_params`] reads them back, checking names and
//! shapes.

use crate::backend::{Backend, MlpSpec};
use crate::real::{Real, Zero};
use crate::state::{StateError, Tensor, TensorData, TensorMap, get_f64};

/// Writes `params` as `{prefix}.{tensor}` entries in canonical layout (f64).
pub(crate) fn export_params<B: Backend>(
    backend: &B,
    params: &B::Params,
    prefix: &str,
    tensors: &mut TensorMap,
) {
    let spec = backend.spec(params);
    let mut flat = vec![B::Scalar::zero(); spec.num_params()];
    backend.params_to_host(params, &mut flat);
    for t in spec.tensors() {
        let data = flat[t.offset..t.offset + t.len()]
            .iter()
            .map(|x| x.f64())
            .collect();
        tensors.insert(
            format!("{prefix}.{}", t.name),
            Tensor {
                shape: t.shape.clone(),
                data: TensorData::F64(data),
            },
        );
    }
}

/// Reads `{prefix}.{tensor}` entries for `spec`, checking names and shapes.
pub(crate) fn import_params<B: Backend>(
    backend: &B,
    spec: &MlpSpec,
    prefix: &str,
    tensors: &TensorMap,
) -> Result<B::Params, StateError> {
    let mut flat = vec![B::Scalar::zero(); spec.num_params()];
    for t in spec.tensors() {
        let src = get_f64(tensors, &format!("{prefix}.{}", t.name), &t.shape)?;
        for (d, &x) in flat[t.offset..t.offset + t.len()].iter_mut().zip(src) {
            *d = B::Scalar::of(x);
        }
    }
    Ok(backend.params_from_host(spec, &flat))
}

/// `src` converted into `dst`, resized to fit.
pub(crate) fn to_scalar<T: Real>(src: &[f32], dst: &mut Vec<T>) {
    dst.resize(src.len(), T::zero());
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = T::of_f32(s);
    }
}
