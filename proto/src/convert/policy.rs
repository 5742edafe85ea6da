//! `GaussianMlpPolicy` ⇄ `pb::Policy`.
//!
//! Decoding builds the policy's typed parts and hands them to
//! `GaussianMlpPolicy::from_parts`, the same check a policy loaded from a file goes through, so
//! every error names the bad field (`sigma[1]`, `mirror.state`). Weights travel column-major
//! (nalgebra's layout); the parts are row-major, so decoding transposes.

use cgps_core::CoreError;
use cgps_core::PolicyLinearization;
use cgps_core::policy::{GaussianMlpPolicy, LayerParts, Mirror, PolicyParts};

use super::packing::{check_len, dim, wire};
use super::trajectory::MAX_DIM;
use crate::pb;
use crate::status::FieldError;

impl From<&GaussianMlpPolicy> for pb::Policy {
    fn from(p: &GaussianMlpPolicy) -> Self {
        let widths = p.widths();
        let theta = p.params();
        let theta = theta.as_slice();
        let mut layers = Vec::with_capacity(widths.len().saturating_sub(1));
        let mut off = 0;
        for w in widths.windows(2) {
            let (inputs, outputs) = (w[0], w[1]);
            let nw = inputs * outputs;
            layers.push(pb::DenseLayer {
                outputs: wire(outputs),
                inputs: wire(inputs),
                weights: theta[off..off + nw].to_vec(),
                bias: theta[off + nw..off + nw + outputs].to_vec(),
            });
            off += nw + outputs;
        }
        let (mean, std) = p.normalization();
        Self {
            state_dim: wire(p.state_dim()),
            action_dim: wire(p.action_dim()),
            input_indices: p.input_indices().iter().map(|&i| wire(i)).collect(),
            input_mean: mean.as_slice().to_vec(),
            input_std: std.as_slice().to_vec(),
            layers,
            sigma: p.sigma_diag().as_slice().to_vec(),
            min_std: p.min_std(),
            mirror: p.mirror().map(|m| pb::PolicyMirror {
                switch: wire(m.switch),
                state: m.state.iter().map(|&i| wire(i)).collect(),
                action: m.action.iter().map(|&i| wire(i)).collect(),
            }),
        }
    }
}

impl TryFrom<pb::Policy> for GaussianMlpPolicy {
    type Error = FieldError;
    fn try_from(p: pb::Policy) -> Result<Self, FieldError> {
        let mut layers = Vec::with_capacity(p.layers.len());
        for (l, layer) in p.layers.into_iter().enumerate() {
            let field = |f: &str| format!("layers[{l}].{f}");
            let rows = dim(&field("outputs"), layer.outputs, MAX_DIM)?;
            let cols = dim(&field("inputs"), layer.inputs, MAX_DIM)?;
            check_len(&field("weights"), &layer.weights, rows, cols)?;
            check_len(&field("bias"), &layer.bias, 1, rows)?;
            let column_major = &layer.weights;
            let weight = (0..rows)
                .flat_map(|i| (0..cols).map(move |j| column_major[i + j * rows]))
                .collect();
            layers.push(LayerParts { rows, cols, weight, bias: layer.bias });
        }
        let index = |i: u32| i as usize;
        let parts = PolicyParts {
            state_dim: dim("state_dim", p.state_dim, MAX_DIM)?,
            action_dim: dim("action_dim", p.action_dim, MAX_DIM)?,
            input_indices: p.input_indices.into_iter().map(index).collect(),
            input_mean: p.input_mean,
            input_std: p.input_std,
            layers,
            sigma: p.sigma,
            min_std: p.min_std,
            mirror: p.mirror.map(|m| Mirror {
                switch: index(m.switch),
                state: m.state.into_iter().map(index).collect(),
                action: m.action.into_iter().map(index).collect(),
            }),
        };
        GaussianMlpPolicy::from_parts(parts).map_err(|e| match e {
            CoreError::InvalidParameter { name, reason } => FieldError::new(name, reason),
            other => FieldError::new("policy", other.to_string()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cgps_core::policy::PolicyConfig;
    use cgps_core::rng::{self, StreamPurpose};

    fn policy() -> GaussianMlpPolicy {
        let config = PolicyConfig { hidden: vec![4, 3], ..PolicyConfig::default() };
        let mut rng = rng::stream(7, 0, 0, StreamPurpose::PolicyInit);
        GaussianMlpPolicy::new(&config, 5, 2, vec![1, 2, 4], &mut rng).expect("valid policy")
    }

    #[test]
    fn policy_round_trips_bitwise() {
        let original = policy();
        let back = GaussianMlpPolicy::try_from(pb::Policy::from(&original)).expect("decodes");
        assert_eq!(back, original);
        assert_eq!(back.params().as_slice(), original.params().as_slice());
    }

    #[test]
    fn a_mirrored_policy_round_trips_and_a_bad_mirror_is_refused() {
        let mirror =
            cgps_core::policy::Mirror { switch: 0, state: vec![0, 2, 1, 3, 4], action: vec![1, 0] };
        let config =
            PolicyConfig { hidden: vec![3], mirror: Some(mirror), ..PolicyConfig::default() };
        let mut rng = rng::stream(8, 0, 0, StreamPurpose::PolicyInit);
        let original =
            GaussianMlpPolicy::new(&config, 5, 2, vec![1, 2, 4], &mut rng).expect("valid policy");
        let back = GaussianMlpPolicy::try_from(pb::Policy::from(&original)).expect("decodes");
        assert_eq!(back, original);
        let mut wire = pb::Policy::from(&original);
        if let Some(m) = wire.mirror.as_mut() {
            m.action = vec![0, 0];
        }
        let err = GaussianMlpPolicy::try_from(wire).expect_err("not a permutation");
        assert_eq!(err.field, "mirror.action", "{err}");
    }

    #[test]
    fn bad_layer_shapes_and_values_are_refused() {
        let mut wire = pb::Policy::from(&policy());
        wire.layers[1].weights.pop();
        assert_eq!(
            GaussianMlpPolicy::try_from(wire).expect_err("short").field,
            "layers[1].weights"
        );
        let mut wire = pb::Policy::from(&policy());
        wire.sigma[0] = -1.0;
        assert_eq!(GaussianMlpPolicy::try_from(wire).expect_err("sigma < 0").field, "sigma[0]");
        let mut wire = pb::Policy::from(&policy());
        wire.layers[0].bias[0] = f64::INFINITY;
        assert_eq!(GaussianMlpPolicy::try_from(wire).expect_err("inf").field, "layers[0].bias");
    }
}
