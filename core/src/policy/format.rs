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

/// A policy's contents, not yet checked: what every decoder (the file format here, the wire
/// message in `cgps-proto`) builds and hands to [`GaussianMlpPolicy::from_parts`], so that
/// one function checks a policy from anywhere and names the field that is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyParts {
    /// n, the full state length the policy accepts.
    pub state_dim: usize,
    /// m.
    pub action_dim: usize,
    /// The state entries the network sees, in input order.
    pub input_indices: Vec<usize>,
    /// Per input: the network sees (x_idx − mean) / std.
    pub input_mean: Vec<f64>,
    /// Per input, > 0.
    pub input_std: Vec<f64>,
    /// Input side first; all but the last are softplus.
    pub layers: Vec<LayerParts>,
    /// σ_j > 0: Σπ = diag(σ_j²), length m.
    pub sigma: Vec<f64>,
    /// The floor on σ_j used when refitting Σπ.
    pub min_std: f64,
    /// The optional mirror (see [`Mirror`]).
    pub mirror: Option<Mirror>,
}

/// One dense layer of [`PolicyParts`]: W is `rows` × `cols` (outputs × inputs).
#[derive(Debug, Clone, PartialEq)]
pub struct LayerParts {
    /// Outputs.
    pub rows: usize,
    /// Inputs.
    pub cols: usize,
    /// Row-major: `weight[i * cols + j]` = W_ij.
    pub weight: Vec<f64>,
    /// Length `rows`.
    pub bias: Vec<f64>,
}

impl GaussianMlpPolicy {
    /// The policy made of `parts`, after checking every shape and value. An error is
    /// [`CoreError::InvalidParameter`] whose name is the field's path in the parts
    /// (`input_std[0]`, `layers[1].weight`, `mirror.state`) and whose reason names it too.
    pub fn from_parts(p: PolicyParts) -> Result<Self> {
        check_indices(&p.input_indices, p.state_dim)
            .map_err(|e| invalid("input_indices", e.to_string()))?;
        let d = p.input_indices.len();
        values("input_mean", &p.input_mean, d, false)?;
        values("input_std", &p.input_std, d, true)?;
        if p.action_dim == 0 {
            return Err(invalid("action_dim", "action_dim is 0".into()));
        }
        values("sigma", &p.sigma, p.action_dim, true)?;
        if let Some(mirror) = &p.mirror {
            mirror.validate(p.state_dim, p.action_dim).map_err(|e| match &e {
                CoreError::InvalidParameter { name, .. } => {
                    invalid(name.trim_start_matches("policy "), e.to_string())
                }
                other => invalid("mirror", other.to_string()),
            })?;
        }
        if !(p.min_std.is_finite() && p.min_std > 0.0) {
            return Err(invalid("min_std", format!("min_std {} is not finite and > 0", p.min_std)));
        }
        if p.layers.len() < 2 {
            let reason = format!("{} layers, expected at least 2", p.layers.len());
            return Err(invalid("layers", reason));
        }
        let mut layers = Vec::with_capacity(p.layers.len());
        let mut fan_in = d;
        let last = p.layers.len() - 1;
        for (l, lp) in p.layers.into_iter().enumerate() {
            let rows = if l == last { p.action_dim } else { lp.rows };
            if lp.rows != rows || lp.cols != fan_in || lp.rows == 0 {
                let reason = format!(
                    "layers[{l}] is {}x{}, expected {}x{fan_in}",
                    lp.rows,
                    lp.cols,
                    if l == last { rows.to_string() } else { "(width >= 1)".into() },
                );
                return Err(invalid(&format!("layers[{l}]"), reason));
            }
            values(&format!("layers[{l}].weight"), &lp.weight, lp.rows * lp.cols, false)?;
            values(&format!("layers[{l}].bias"), &lp.bias, lp.rows, false)?;
            layers.push(Layer {
                weight: DMatrix::from_row_slice(lp.rows, lp.cols, &lp.weight),
                bias: DVector::from_vec(lp.bias),
            });
            fan_in = lp.rows;
        }
        Ok(Self {
            state_dim: p.state_dim,
            input_indices: p.input_indices,
            input_mean: DVector::from_vec(p.input_mean),
            input_std: DVector::from_vec(p.input_std),
            layers,
            sigma: DVector::from_vec(p.sigma),
            min_std: p.min_std,
            mirror: p.mirror,
        })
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
        let layers = f
            .layers
            .into_iter()
            .map(|l| LayerParts { rows: l.rows, cols: l.cols, weight: l.weight, bias: l.bias })
            .collect();
        let parts = PolicyParts {
            state_dim: f.state_dim,
            action_dim: f.action_dim,
            input_indices: f.input_indices,
            input_mean: f.input_mean,
            input_std: f.input_std,
            layers,
            sigma: f.sigma,
            min_std: f.min_std,
            mirror: f.mirror,
        };
        Self::from_parts(parts).map_err(|e| match e {
            CoreError::InvalidParameter { reason, .. } => bad(reason),
            other => bad(other.to_string()),
        })
    }
}

impl GaussianMlpPolicy {
    /// The policy in the version-1 format (see the [module docs](self)), as UTF-8 JSON.
    pub fn to_bytes(&self) -> Vec<u8> {
        // Serializing plain numbers, strings and vectors into memory cannot fail.
        serde_json::to_vec_pretty(&PolicyFile::from(self.clone()))
            .expect("a policy serializes to JSON")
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

/// Checks an array's length, finiteness and (when `positive`) sign.
fn values(what: &str, v: &[f64], len: usize, positive: bool) -> Result<()> {
    if v.len() != len {
        return Err(invalid(what, format!("{what} has {} entries, expected {len}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid(&format!("{what}[{i}]"), format!("{what}[{i}] is not finite")));
    }
    if positive && let Some(i) = v.iter().position(|&x| x <= 0.0) {
        let reason = format!("{what}[{i}] = {} is not > 0", v[i]);
        return Err(invalid(&format!("{what}[{i}]"), reason));
    }
    Ok(())
}

/// A bad field of [`PolicyParts`].
fn invalid(field: &str, reason: String) -> CoreError {
    CoreError::InvalidParameter { name: field.into(), reason }
}

fn bad(reason: String) -> CoreError {
    CoreError::Format { what: "policy".into(), reason }
}
