//! The versioned save format of [`GaussianMlpPolicy`].
//!
//! A policy is stored as one JSON object (UTF-8), version 1:
//!
//! ```json
//! {
//!   "format": "cgps-policy",        // magic: always this string
//!   "version": 1,                   // the layout below; other versions are rejected
//!   "activation": "softplus",       // hidden-layer activation, a = log(1 + e^z)
//!   "state_dim": 18,                // n, the full state length the policy accepts
//!   "action_dim": 6,                // m
//!   "input_indices": [1, 2, ...],   // the state entries the network sees, in input order
//!   "input_mean": [...],            // per input: the network sees (x_idx - mean) / std
//!   "input_std": [...],             // per input, > 0
//!   "layers": [                     // input side first; all but the last are softplus
//!     { "rows": 50, "cols": 17,     // W is rows x cols: rows = outputs, cols = inputs
//!       "weight": [...],            // row-major: weight[i * cols + j] = W_ij
//!       "bias": [...] }             // length rows
//!   ],
//!   "sigma": [...],                 // σ_j > 0: Σπ = diag(σ_j²), length m
//!   "min_std": 0.0001,              // the floor on σ_j used when refitting Σπ
//!   "mirror": {                     // optional: the network sees mirrored states where
//!     "switch": 18,                 //   x[switch] > 0: x'[i] = x[state[i]], u[j] = o[action[j]]
//!     "state": [...], "action": [...] }   // (both involutions; absent: no mirror)
//! }
//! ```
//!
//! Numbers are written in the shortest form that parses back to the same f64, and parsed
//! exactly (serde_json's `float_roundtrip`), so save → load is bitwise. Loading checks every
//! shape and value and names what is wrong ([`CoreError::Format`]). The same layout is the
//! policy's serde representation, so a policy embedded in a checkpoint or a job is versioned
//! and checked the same way. docs/policy-format.md repeats this description.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::mirror::Mirror;
use super::mlp::{GaussianMlpPolicy, Layer, check_indices};
use crate::error::{CoreError, Result};

/// The magic string in the `format` field.
pub const POLICY_FORMAT: &str = "cgps-policy";
/// The only version this build reads and writes.
pub const POLICY_FORMAT_VERSION: u32 = 1;
const ACTIVATION: &str = "softplus";

/// The on-disk (and serde) form of a policy, version 1.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PolicyFile {
    format: String,
    version: u32,
    activation: String,
    state_dim: usize,
    action_dim: usize,
    input_indices: Vec<usize>,
    input_mean: Vec<f64>,
    input_std: Vec<f64>,
    layers: Vec<LayerFile>,
    sigma: Vec<f64>,
    min_std: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mirror: Option<Mirror>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerFile {
    rows: usize,
    cols: usize,
    weight: Vec<f64>,
    bias: Vec<f64>,
}

impl From<GaussianMlpPolicy> for PolicyFile {
    fn from(p: GaussianMlpPolicy) -> Self {
        let layers = p
            .layers
            .iter()
            .map(|l| LayerFile {
                rows: l.weight.nrows(),
                cols: l.weight.ncols(),
                weight: l.weight.transpose().as_slice().to_vec(),
                bias: l.bias.as_slice().to_vec(),
            })
            .collect();
        Self {
            format: POLICY_FORMAT.into(),
            version: POLICY_FORMAT_VERSION,
            activation: ACTIVATION.into(),
            state_dim: p.state_dim,
            action_dim: p.sigma.len(),
            input_indices: p.input_indices,
            input_mean: p.input_mean.as_slice().to_vec(),
            input_std: p.input_std.as_slice().to_vec(),
            layers,
            sigma: p.sigma.as_slice().to_vec(),
            min_std: p.min_std,
            mirror: p.mirror,
        }
    }
}

impl TryFrom<PolicyFile> for GaussianMlpPolicy {
    type Error = CoreError;

    fn try_from(f: PolicyFile) -> Result<Self> {
        check_header(&f.format, u64::from(f.version))?;
        if f.activation != ACTIVATION {
            return Err(bad(format!(
                "activation is \"{}\", expected \"{ACTIVATION}\"",
                f.activation
            )));
        }
        check_indices(&f.input_indices, f.state_dim).map_err(|e| bad(e.to_string()))?;
        let d = f.input_indices.len();
        values("input_mean", &f.input_mean, d, false)?;
        values("input_std", &f.input_std, d, true)?;
        if f.action_dim == 0 {
            return Err(bad("action_dim is 0".into()));
        }
        values("sigma", &f.sigma, f.action_dim, true)?;
        if let Some(mirror) = &f.mirror {
            mirror.validate(f.state_dim, f.action_dim).map_err(|e| bad(e.to_string()))?;
        }
        if !(f.min_std.is_finite() && f.min_std > 0.0) {
            return Err(bad(format!("min_std {} is not finite and > 0", f.min_std)));
        }
        if f.layers.len() < 2 {
            return Err(bad(format!("{} layers, expected at least 2", f.layers.len())));
        }
        let mut layers = Vec::with_capacity(f.layers.len());
        let mut fan_in = d;
        let last = f.layers.len() - 1;
        for (l, lf) in f.layers.into_iter().enumerate() {
            let rows = if l == last { f.action_dim } else { lf.rows };
            if lf.rows != rows || lf.cols != fan_in || lf.rows == 0 {
                return Err(bad(format!(
                    "layers[{l}] is {}x{}, expected {}x{fan_in}",
                    lf.rows,
                    lf.cols,
                    if l == last { rows.to_string() } else { "(width >= 1)".into() },
                )));
            }
            values(&format!("layers[{l}].weight"), &lf.weight, lf.rows * lf.cols, false)?;
            values(&format!("layers[{l}].bias"), &lf.bias, lf.rows, false)?;
            layers.push(Layer {
                weight: DMatrix::from_row_slice(lf.rows, lf.cols, &lf.weight),
                bias: DVector::from_vec(lf.bias),
            });
            fan_in = lf.rows;
        }
        Ok(Self {
            state_dim: f.state_dim,
            input_indices: f.input_indices,
            input_mean: DVector::from_vec(f.input_mean),
            input_std: DVector::from_vec(f.input_std),
            layers,
            sigma: DVector::from_vec(f.sigma),
            min_std: f.min_std,
            mirror: f.mirror,
        })
    }
}

impl GaussianMlpPolicy {
    /// The policy in the version-1 format (see the [module docs](self)), as UTF-8 JSON.
    pub fn to_bytes(&self) -> Vec<u8> {
        // Serializing plain numbers, strings and vectors into memory cannot fail.
        serde_json::to_vec_pretty(&PolicyFile::from(self.clone())).unwrap_or_default()
    }

    /// Reads a policy written by [`Self::to_bytes`]. Errors are [`CoreError::Format`] naming
    /// the problem: not JSON (with the position), bad magic, unsupported version, a missing or
    /// unknown field, a wrong layer shape, a non-finite or non-positive value.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        // The header is checked on an untyped value first, so that a file of another version
        // is reported as such rather than as a field mismatch.
        let value: serde_json::Value =
            serde_json::from_slice(bytes).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let format = value.get("format").and_then(|v| v.as_str());
        let version = value.get("version").and_then(|v| v.as_u64());
        match (format, version) {
            (Some(f), Some(v)) => check_header(f, v)?,
            (None, _) => return Err(bad("bad magic: no \"format\" string field".into())),
            (Some(_), None) => return Err(bad("no integer \"version\" field".into())),
        }
        let file: PolicyFile =
            serde_json::from_value(value).map_err(|e| bad(format!("invalid field: {e}")))?;
        Self::try_from(file)
    }

    /// Writes [`Self::to_bytes`] to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_bytes())
            .map_err(|e| CoreError::Io { path: path.display().to_string(), message: e.to_string() })
    }

    /// Reads a policy file written by [`Self::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| CoreError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_bytes(&bytes)
    }
}

fn check_header(format: &str, version: u64) -> Result<()> {
    if format != POLICY_FORMAT {
        return Err(bad(format!(
            "bad magic: format is \"{format}\", expected \"{POLICY_FORMAT}\""
        )));
    }
    if version != u64::from(POLICY_FORMAT_VERSION) {
        return Err(bad(format!(
            "unsupported version {version} (this build reads version {POLICY_FORMAT_VERSION})"
        )));
    }
    Ok(())
}

/// Checks a stored array's length, finiteness and (when `positive`) sign.
fn values(what: &str, v: &[f64], len: usize, positive: bool) -> Result<()> {
    if v.len() != len {
        return Err(bad(format!("{what} has {} entries, expected {len}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(bad(format!("{what}[{i}] is not finite")));
    }
    if positive && let Some(i) = v.iter().position(|&x| x <= 0.0) {
        return Err(bad(format!("{what}[{i}] = {} is not > 0", v[i])));
    }
    Ok(())
}

fn bad(reason: String) -> CoreError {
    CoreError::Format { what: "policy".into(), reason }
}
