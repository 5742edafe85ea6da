//! `GaussianMlpPolicy` ⇄ `pb::Policy`.
//!
//! Decoding goes through the policy's versioned serde layout (`cgps-policy` version 1, see
//! `core::policy::format`), so a policy from the wire is checked by exactly the same code as a
//! policy loaded from a file. Weights travel column-major (nalgebra's layout); the file layout
//! is row-major, so decoding transposes.

use cgps_core::PolicyLinearization;
use cgps_core::policy::{GaussianMlpPolicy, POLICY_FORMAT, POLICY_FORMAT_VERSION};
use nalgebra::DMatrix;
use serde_json::json;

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
        for (l, layer) in p.layers.iter().enumerate() {
            let field = |f: &str| format!("layers[{l}].{f}");
            let rows = dim(&field("outputs"), layer.outputs, MAX_DIM)?;
            let cols = dim(&field("inputs"), layer.inputs, MAX_DIM)?;
            check_len(&field("weights"), &layer.weights, rows, cols)?;
            check_len(&field("bias"), &layer.bias, 1, rows)?;
            let row_major = DMatrix::from_column_slice(rows, cols, &layer.weights).transpose();
            layers.push(json!({
                "rows": rows, "cols": cols,
                "weight": row_major.as_slice(),
                "bias": layer.bias,
            }));
        }
        let mut file = json!({
            "format": POLICY_FORMAT,
            "version": POLICY_FORMAT_VERSION,
            "activation": "softplus",
            "state_dim": p.state_dim,
            "action_dim": p.action_dim,
            "input_indices": p.input_indices,
            "input_mean": p.input_mean,
            "input_std": p.input_std,
            "layers": layers,
            "sigma": p.sigma,
            "min_std": p.min_std,
        });
        if let Some(m) = p.mirror {
            file["mirror"] = json!({ "switch": m.switch, "state": m.state, "action": m.action });
        }
        serde_json::from_value(file).map_err(|e| FieldError::new("policy", e.to_string()))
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
        assert!(err.to_string().contains("mirror"), "{err}");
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
        assert_eq!(GaussianMlpPolicy::try_from(wire).expect_err("sigma < 0").field, "policy");
        let mut wire = pb::Policy::from(&policy());
        wire.layers[0].bias[0] = f64::INFINITY;
        assert_eq!(GaussianMlpPolicy::try_from(wire).expect_err("inf").field, "layers[0].bias");
    }
}
