//! Seeded weight initialisation: candle's CPU initialisers draw from a thread RNG, so a fixed
//! seed would not give a fixed model. After building a network on a `VarMap`, [`seed_vars`]
//! overwrites every variable (in name order) from [`SplitMix64`], with PyTorch's default
//! bounds: weights U(±1/√fan_in), biases zero.

use candle_core::{Tensor, Var};
use candle_nn::VarMap;

use crate::rng::SplitMix64;

/// Re-initialise all variables of `vars` from `seed`. Variables whose name starts with one of
/// `small` get their weights scaled by `small_gain` (used for output layers that should start
/// near zero, i.e. the identity warp).
pub fn seed_vars(vars: &VarMap, seed: u64, small: &[&str], small_gain: f64) -> candle_core::Result<()> {
    let mut rng = SplitMix64::new(seed);
    for (name, var) in sorted_vars(vars) {
        let shape = var.shape().clone();
        let dims = shape.dims();
        let n = shape.elem_count();
        let values: Vec<f32> = if name.ends_with("bias") || dims.len() < 2 {
            vec![0.0; n]
        } else {
            let fan_in: usize = dims[1..].iter().product();
            let gain = if small.iter().any(|p| name.starts_with(p)) { small_gain } else { 1.0 };
            let bound = gain / (fan_in as f64).sqrt();
            (0..n).map(|_| ((rng.uniform() * 2.0 - 1.0) * bound) as f32).collect()
        };
        var.set(&Tensor::from_vec(values, dims, var.device())?.to_dtype(var.dtype())?)?;
    }
    Ok(())
}

/// The variables of a `VarMap` sorted by name.
pub fn sorted_vars(vars: &VarMap) -> Vec<(String, Var)> {
    let data = vars.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}
