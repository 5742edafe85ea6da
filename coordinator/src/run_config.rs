//! `RunConfig`: the TOML run config `{ task, cgps, output }`, parsed so that every error names
//! the field by its path (`cgps.duals.eta`, `task.horizon`).

use cgps_core::CoreError;
use cgps_core::cgps::Algorithm;
use cgps_core::cgps::CgpsConfig;
use cgps_proto::limits::{MAX_DIM, MAX_JOB_ITERATIONS, MAX_JOB_MESSAGE_BYTES};
use cgps_sim::TaskSpec;
use serde::{Deserialize, Serialize};

/// The validated settings of each robot's runs, as run-config TOML (the comments in each file
/// say why each value is what it is).
const SWIMMER_DEFAULTS: &str = include_str!("defaults/swimmer.toml");
const WALKER_DEFAULTS: &str = include_str!("defaults/walker.toml");

/// The defaults of the robot a config names (`task.robot.kind`), or none when it names no
/// known robot (deserialization then reports the field).
///
/// The library's own defaults (`CgpsConfig::default()`) are neutral starting points for any
/// problem; the settings that make the paper's tasks learn differ between the swimmer and
/// the walker (cost scale and its ramp, η, samples, the fit), so a run config takes them
/// from its robot. A config's own values always win, field by field.
pub fn robot_defaults(config: &toml::Table) -> Option<toml::Table> {
    let kind = config.get("task")?.get("robot")?.get("kind")?.as_str()?;
    let text = match kind {
        "swimmer" => SWIMMER_DEFAULTS,
        "walker" => WALKER_DEFAULTS,
        _ => return None,
    };
    Some(toml::from_str(text).expect("the embedded robot defaults are valid TOML"))
}

/// Puts `defaults` under `table`: every key `table` lacks is taken from `defaults`, tables are
/// merged key by key, and any other value of `table` (arrays included) stays as it is.
fn merge_under(table: &mut toml::Table, defaults: toml::Table) {
    for (key, default) in defaults {
        match (table.get_mut(&key), default) {
            (None, default) => {
                table.insert(key, default);
            }
            (Some(toml::Value::Table(mine)), toml::Value::Table(theirs)) => {
                merge_under(mine, theirs);
            }
            (Some(_), _) => {}
        }
    }
}

/// A run config that cannot be used, naming the field by its path in the config
/// (`config.cgps.duals.eta`). The API answers it as `INVALID_ARGUMENT` with a
/// `google.rpc.BadRequest` violation of that field; the command line prints it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConfigError {
    /// The field's path, dot-separated, starting with `config`.
    pub field: String,
    /// Why it was rejected.
    pub reason: String,
}

impl ConfigError {
    fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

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
    /// Parses and validates a TOML run config. Fields the config leaves out take its robot's
    /// validated defaults ([`robot_defaults`]), then the library's. The error's field is
    /// `config.<path>`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::new("config", e.message()))?;
        if let Some(defaults) = robot_defaults(&table) {
            merge_under(&mut table, defaults);
        }
        let config: RunConfig = serde_path_to_error::deserialize(table).map_err(|e| {
            let path = e.path().to_string();
            let field = if path.is_empty() || path == "." {
                "config".to_string()
            } else {
                format!("config.{path}")
            };
            ConfigError::new(field, e.into_inner().message())
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks the task and the algorithm's parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.task.validate().map_err(|e| match &e {
            cgps_sim::SimError::InvalidParameter { name, .. } => {
                ConfigError::new(format!("config.task.{name}"), e.to_string())
            }
            _ => ConfigError::new("config.task", e.to_string()),
        })?;
        self.cgps.validate().map_err(|e| match &e {
            CoreError::InvalidParameter { name, .. } => {
                ConfigError::new(format!("config.cgps.{name}"), e.to_string())
            }
            _ => ConfigError::new("config.cgps", e.to_string()),
        })?;
        self.check_job_limits()
    }

    /// The counts every job of the run will carry, against the limits its receiver checks
    /// (`cgps_proto::limits`): refused here, at submit, rather than by the first worker.
    fn check_job_limits(&self) -> Result<(), ConfigError> {
        let b = &self.cgps.baselines;
        let counts = [
            ("samples_per_condition", self.cgps.samples_per_condition, MAX_DIM),
            ("inner_iterations", self.cgps.inner_iterations, MAX_JOB_ITERATIONS),
            ("baselines.cwr_rollouts", b.cwr_rollouts, MAX_DIM),
            ("baselines.dagger_rollouts", b.dagger_rollouts, MAX_DIM),
        ];
        for (name, value, max) in counts {
            if value > max {
                return Err(ConfigError::new(
                    format!("config.cgps.{name}"),
                    format!("{value} exceeds the limit {max} of one job"),
                ));
            }
        }
        self.check_job_bytes()
    }

    /// The size of the largest job result the run will send (`job_result_bytes`) against the
    /// message limit both ends enforce: refused at submit, naming the count that makes it big,
    /// rather than when the first result comes back.
    fn check_job_bytes(&self) -> Result<(), ConfigError> {
        let (name, rollouts) = self.rollouts_per_job();
        let bytes = self.job_result_bytes();
        if bytes > MAX_JOB_MESSAGE_BYTES {
            return Err(ConfigError::new(
                format!("config.cgps.{name}"),
                format!(
                    "a job result would carry about {} MiB ({rollouts} rollouts of {} steps), \
                     above the {} MiB limit of one job message; lower it or the horizon",
                    bytes >> 20,
                    self.task.horizon(),
                    MAX_JOB_MESSAGE_BYTES >> 20
                ),
            ));
        }
        Ok(())
    }

    /// The most rollouts one job of this run's method returns, and the setting that asks for
    /// them: each condition's share of cost-weighted regression's rollouts, DAGGER's or ISGPS's
    /// rollouts with the samples, or the samples alone.
    fn rollouts_per_job(&self) -> (&'static str, usize) {
        let c = &self.cgps;
        let samples = c.samples_per_condition;
        match c.algorithm {
            Algorithm::CostWeightedRegression => (
                "baselines.cwr_rollouts",
                c.baselines.cwr_rollouts.div_ceil(self.task.train.len().max(1)),
            ),
            Algorithm::Dagger => {
                ("baselines.dagger_rollouts", c.baselines.dagger_rollouts + samples)
            }
            Algorithm::Isgps | Algorithm::IsgpsAdapted => (
                "isgps.guiding_samples",
                c.isgps.guiding_samples + c.isgps.policy_samples + samples,
            ),
            _ => ("samples_per_condition", samples),
        }
    }

    /// An estimate of the memory the coordinator holds for this run at its peak, bytes: per
    /// training condition, q_i three times (the run's state, the job being encoded, the result
    /// being decoded) and the largest job result's rollouts twice (decoded, and gathered for
    /// the policy fit). docs/service.md ("Admission") has the reasoning; a test measures it.
    pub fn memory_bytes(&self) -> usize {
        let (q, rollouts) = self.job_sizes();
        self.task.train.len() * (3 * q + 2 * rollouts)
    }

    /// An upper estimate of the largest job result, bytes: the new q_i and its rollouts, with
    /// 10% for the wire's framing and field tags.
    pub fn job_result_bytes(&self) -> usize {
        let (q, rollouts) = self.job_sizes();
        (q + rollouts) * 11 / 10
    }

    /// One condition's q_i (T × (n + m + nm + m² + n²) doubles) and the rollouts of its largest
    /// job result (T × (n + m + 1) doubles each), bytes.
    fn job_sizes(&self) -> (usize, usize) {
        let model = self.task.robot.as_robot().model();
        let features = if self.task.gait_features { cgps_sim::dynamics::GAIT_FEATURES } else { 0 };
        let (n, m) = (model.state_dim() + features, model.action_dim());
        let t = self.task.horizon();
        let q = t * (n + m + n * m + m * m + n * n) * 8;
        let rollouts = self.rollouts_per_job().1 * t * (n + m + 1) * 8;
        (q, rollouts)
    }

    /// The config with every default filled in, as TOML (what `config.toml` of a run holds).
    pub fn to_toml(&self) -> String {
        // Every field is a plain number, string, array or table with string keys, and NaN and
        // infinities have TOML spellings, so serializing cannot fail.
        toml::to_string_pretty(self).expect("a run config serializes to TOML")
    }

    /// A fingerprint of the resolved config (64-bit FNV-1a of [`Self::to_toml`], hex): two
    /// configs with the same fingerprint are the same run, whatever each file spells out
    /// and whatever it leaves to the defaults. docs/RESULTS.md lists each shipped config's
    /// fingerprint beside its measured verdict, and a test checks they still match.
    pub fn fingerprint(&self) -> String {
        let hash = self.to_toml().bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        format!("{hash:016x}")
    }

    /// The task spec as the JSON document jobs carry.
    pub fn task_spec_json(&self) -> String {
        // String keys and plain values only: serializing cannot fail.
        serde_json::to_string(&self.task).expect("a task spec serializes to JSON")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WALKER: &str = "[task]\nhorizon = 500\n[task.robot]\nkind = \"walker\"\n\
        [cgps]\nalgorithm = \"cost_weighted_regression\"\n[cgps.policy]\nhidden = [50]\n";

    #[test]
    fn a_result_too_large_for_one_message_is_refused_at_submit_naming_its_count() {
        // One condition takes all of cost-weighted regression's rollouts, so its results are
        // the largest a default walker run sends.
        let config = RunConfig::parse(WALKER).expect("fits");
        let bytes = config.job_result_bytes();
        assert!((100 << 20..120 << 20).contains(&bytes), "{bytes}");
        let big = format!("{WALKER}[cgps.baselines]\ncwr_rollouts = 3000\n");
        let e = RunConfig::parse(&big).expect_err("about 330 MB");
        assert_eq!(e.field, "config.cgps.baselines.cwr_rollouts", "{e}");
        assert!(e.reason.contains("above the 256 MiB limit"), "{e}");
        // Spread over three conditions, the same rollouts fit.
        let three = big.replace("[cgps]", "[[task.train]]\n[[task.train]]\n[[task.train]]\n[cgps]");
        RunConfig::parse(&three).expect("a third of them per job");
    }
}
