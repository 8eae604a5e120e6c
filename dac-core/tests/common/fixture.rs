//! Reading the official-code fixtures of `dac-core/tests/fixtures/` (JSON
//! written by `scripts/official/*/record_fixture.py`) and comparing
//! against them, shared by `crossq_official.rs` and `simbav2_official.rs`.

use dac_core::replay::Batch;
use dac_core::state::{Tensor, TensorData};
use serde_json::Value;

/// The fixture `name`.
pub fn load(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("fixture")).expect("json")
}

/// Every number of a nested array, in order.
pub fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        _ => panic!("not numeric: {v}"),
    }
}

/// An f64 snapshot tensor.
pub fn tensor(data: Vec<f64>, shape: Vec<usize>) -> Tensor {
    Tensor {
        shape,
        data: TensorData::F64(data),
    }
}

/// Equal to round-off relative to the tensor's largest entry, plus `floor`.
pub fn close_with(what: &str, ours: &[f64], official: &[f64], tol: f64, floor: f64) {
    assert_eq!(ours.len(), official.len(), "{what}: length");
    let scale = official.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (k, (a, b)) in ours.iter().zip(official).enumerate() {
        assert!(
            (a - b).abs() <= tol * scale + floor,
            "{what}[{k}]: ours {a}, official {b} (scale {scale})"
        );
    }
}

/// A recorded batch; `keys` names its observation, action, reward, done
/// and next-observation entries (each recorder's own names).
pub fn batch_of(v: &Value, obs: usize, act: usize, keys: [&str; 5]) -> Batch {
    let [o, a, r, d, next] = keys;
    let n = floats(&v[r]).len();
    let mut b = Batch::new(n, obs, act);
    let f32s = |k: &str| floats(&v[k]).iter().map(|&x| x as f32).collect::<Vec<_>>();
    b.obs = f32s(o);
    b.action = f32s(a);
    b.reward = f32s(r);
    b.mask = floats(&v[d]).iter().map(|&x| (1.0 - x) as f32).collect();
    b.next_obs = f32s(next);
    b
}
