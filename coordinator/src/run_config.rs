//! `RunConfig`: the TOML run config `{ task, cgps, output }`, parsed so that every error names
//! the field by its path (`cgps.duals.eta`, `task.horizon`).

use cgps_core::cgps::CgpsConfig;
use cgps_proto::FieldError;
use cgps_sim::TaskSpec;
use serde::{Deserialize, Serialize};

/// What `cgps train` writes besides the policy; ignored by a standalone coordinator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Render the policy's rollouts every this many iterations (0: only at the end). Default 5.
    pub render_every: u64,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self { render_every: 5 }
    }
}

/// One run: the task (robot, conditions, horizon, cost), the algorithm's parameters and the
/// output options. Typos are errors (`deny_unknown_fields` at every level).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The task, as the simulator describes it.
    pub task: TaskSpec,
    /// The parameters of Algorithm 1 (every field defaulted).
    #[serde(default)]
    pub cgps: CgpsConfig,
    /// Output options of `cgps train`.
    #[serde(default)]
    pub output: OutputConfig,
}

impl RunConfig {
    /// Parses and validates a TOML run config. The error's field is `config.<path>`.
    pub fn parse(text: &str) -> Result<Self, FieldError> {
        let de = toml::Deserializer::parse(text)
            .map_err(|e| FieldError::new("config", e.message().to_string()))?;
        let config: RunConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let field = if path.is_empty() || path == "." {
                "config".to_string()
            } else {
                format!("config.{path}")
            };
            FieldError::new(field, e.into_inner().message().to_string())
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the task and the algorithm's parameters.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.task.validate().map_err(|e| match &e {
            cgps_sim::SimError::InvalidParameter { name, .. } => {
                FieldError::new(format!("config.task.{name}"), e.to_string())
            }
            _ => FieldError::new("config.task", e.to_string()),
        })?;
        self.cgps.validate().map_err(|e| FieldError::from_core("config.cgps", &e))?;
        Ok(())
    }

    /// The config with every default filled in, as TOML (what `config.toml` of a run holds).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The task spec as the JSON document jobs carry.
    pub fn task_spec_json(&self) -> String {
        serde_json::to_string(&self.task).unwrap_or_default()
    }
}
