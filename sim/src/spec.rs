//! [`TaskSpec`]: the serde description of a task (robot, conditions, horizon, cost,
//! demonstrations, initialization), and its validation.
//!
//! A spec is what a run config names and what a worker receives; `TaskSpec::build` turns it
//! into a [`crate::Task`]. Every struct denies unknown fields, so a typo is an error, and
//! `validate` names the offending field.

use serde::{Deserialize, Serialize};

use crate::cost::CostParams;
use crate::demo::SimbiconParams;
use crate::error::{Result, SimError, invalid};
use crate::init::InitParams;
use crate::push::PushSpec;
use crate::robots::{SwimmerParams, WalkerParams};
use crate::terrain::{TerrainSpec, UnevenTerrainParams};

/// Which robot, with its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RobotSpec {
    /// The n-link swimmer (n = 2 (links + 2), m = links − 1).
    Swimmer(SwimmerParams),
    /// The 7-link walker (n = 18, m = 6).
    Walker(WalkerParams),
}

/// A perturbation of the robot's nominal initial state, drawn from a seeded normal
/// distribution (root x is never perturbed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialPerturbation {
    /// Seed of the draw. Default 0.
    pub seed: u64,
    /// Standard deviation of the perturbation of every coordinate but root x, rad or m.
    /// Default 0 (the nominal state).
    pub position_std: f64,
    /// Standard deviation of the perturbation of every velocity, rad/s or m/s. Default 0.
    pub velocity_std: f64,
    /// Standard deviation of p(x_1) around the perturbed mean (the covariance is diagonal,
    /// 0 for root x), same units. Default 0: a point mass.
    pub spread_std: f64,
}

impl Default for InitialPerturbation {
    fn default() -> Self {
        Self { seed: 0, position_std: 0.0, velocity_std: 0.0, spread_std: 0.0 }
    }
}

/// One initial condition: its ground, push and initial-state perturbation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ConditionSpec {
    /// The ground. Default flat.
    pub terrain: TerrainSpec,
    /// A push on the torso, if any (walker only). Default none.
    pub push: Option<PushSpec>,
    /// The initial state. Default: the robot's nominal initial state.
    pub initial: InitialPerturbation,
}

/// Thresholds of [`crate::Task::success`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SuccessParams {
    /// Walker: the torso centre must stay at least this high above the ground, m. Default 0.8
    /// (the standing height is 1.23 m; a fallen walker's torso is below 0.5 m).
    pub min_height: f64,
    /// Walker: |torso angle| must stay below this, rad. Default 0.8 (about 45°).
    pub max_torso_angle: f64,
    /// The mean forward velocity must reach this fraction of the target. Default 0.8.
    pub velocity_fraction: f64,
}

impl Default for SuccessParams {
    fn default() -> Self {
        Self { min_height: 0.8, max_torso_angle: 0.8, velocity_fraction: 0.8 }
    }
}

/// A whole task. Fields left out take the robot's defaults (see the getters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The robot.
    pub robot: RobotSpec,
    /// Time step, s, in (0, 0.1]. Default: swimmer 0.05, walker 0.01.
    #[serde(default)]
    pub dt: Option<f64>,
    /// Horizon T (time steps), 2..=100000. Default: swimmer 200 (10 s), walker 500 (5 s).
    #[serde(default)]
    pub horizon: Option<usize>,
    /// Cost weights and targets. Default: [`CostParams::swimmer_default`] or
    /// [`CostParams::walker_default`].
    #[serde(default)]
    pub cost: Option<CostParams>,
    /// Training conditions (each gets a trajectory distribution q_i). Default: one, flat.
    #[serde(default = "one_flat_condition")]
    pub train: Vec<ConditionSpec>,
    /// Held-out test conditions. Default none.
    #[serde(default)]
    pub test: Vec<ConditionSpec>,
    /// Success thresholds.
    #[serde(default)]
    pub success: SuccessParams,
    /// The walker's demonstration controller.
    #[serde(default)]
    pub demo: SimbiconParams,
    /// How initial trajectory distributions are computed.
    #[serde(default)]
    pub init: InitParams,
    /// Walker only: extend the state with the gait the demonstration controller reads from
    /// it (stance leg, Strike weight, distance from the stance ankle to the centre of mass;
    /// `RobotDynamics::with_gait_features`), so that the policy sees them as inputs, much as
    /// the contact and kinematic features of the paper's prior walker work. Default false.
    #[serde(default)]
    pub gait_features: bool,
    /// Walker only, with `gait_features`: the policy sees the legs in the stance frame, the
    /// stance leg's joints first (`Task::policy_mirror`, a `cgps_core::policy::Mirror` keyed
    /// on the stance-leg feature, which is then not an input), so one network serves both
    /// legs' steps. Default false.
    #[serde(default)]
    pub stance_frame: bool,
}

fn one_flat_condition() -> Vec<ConditionSpec> {
    vec![ConditionSpec::default()]
}

impl TaskSpec {
    /// The 3-link swimmer, one training condition from rest, T = 200 at dt = 0.05 s (10 s:
    /// the gait needs about one 1 s stroke to start, so a longer horizon is what lets the mean
    /// velocity over the horizon approach the target). Success is a mean forward velocity of at
    /// least 80% of the cost's 0.4 m/s target. The swimmer's iLQG gets up to 200 iterations
    /// (from rest it reaches about 95% of the target).
    pub fn swimmer_default() -> Self {
        let mut init = InitParams::default();
        init.ilqg.max_iterations = 200;
        Self {
            robot: RobotSpec::Swimmer(SwimmerParams::default()),
            dt: None,
            horizon: None,
            cost: None,
            train: one_flat_condition(),
            test: vec![],
            success: SuccessParams::default(),
            demo: SimbiconParams::default(),
            init,
            gait_features: false,
            stance_frame: false,
        }
    }

    /// The walker on flat ground, one training condition, T = 500 at dt = 0.01 s.
    pub fn walker_default() -> Self {
        Self {
            robot: RobotSpec::Walker(WalkerParams::default()),
            success: SuccessParams::default(),
            init: InitParams::default(),
            ..Self::swimmer_default()
        }
    }

    /// The walker on uneven terrain: train on `train_seeds`, test on `test_seeds`, slopes up
    /// to 10°.
    pub fn walker_terrain(train_seeds: &[u64], test_seeds: &[u64]) -> Self {
        let cond = |&seed: &u64| ConditionSpec {
            terrain: TerrainSpec::Uneven(UnevenTerrainParams {
                seed,
                ..UnevenTerrainParams::default()
            }),
            ..ConditionSpec::default()
        };
        Self {
            train: train_seeds.iter().map(cond).collect(),
            test: test_seeds.iter().map(cond).collect(),
            ..Self::walker_default()
        }
    }

    /// Parses a TOML task description and validates it.
    pub fn from_toml(text: &str) -> Result<Self> {
        let spec: Self = toml_from_str(text)?;
        spec.validate()?;
        Ok(spec)
    }

    /// The time step, s.
    pub fn dt(&self) -> f64 {
        self.dt.unwrap_or(match self.robot {
            RobotSpec::Swimmer(_) => 0.05,
            RobotSpec::Walker(_) => 0.01,
        })
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon.unwrap_or(match self.robot {
            RobotSpec::Swimmer(_) => 200,
            RobotSpec::Walker(_) => 500,
        })
    }

    /// The cost parameters.
    pub fn cost(&self) -> CostParams {
        self.cost.clone().unwrap_or_else(|| match self.robot {
            RobotSpec::Swimmer(_) => CostParams::swimmer_default(),
            RobotSpec::Walker(_) => CostParams::walker_default(),
        })
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        match &self.robot {
            RobotSpec::Swimmer(p) => p.validate()?,
            RobotSpec::Walker(p) => p.validate()?,
        }
        let dt = self.dt();
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            return Err(invalid("dt", format!("must be in (0, 0.1] s, got {dt}")));
        }
        let horizon = self.horizon();
        if !(2..=100_000).contains(&horizon) {
            return Err(invalid("horizon", format!("must be in 2..=100000, got {horizon}")));
        }
        self.cost().validate()?;
        if matches!(self.robot, RobotSpec::Swimmer(_)) {
            if self.gait_features {
                return Err(invalid("gait_features", "only the walker has a gait"));
            }
            if self.stance_frame {
                return Err(invalid("stance_frame", "only the walker has legs"));
            }
            if self.init.demo_policy.is_some() {
                return Err(invalid("init.demo_policy", "the swimmer has no demonstration"));
            }
        }
        if self.stance_frame && !self.gait_features {
            return Err(invalid("stance_frame", "needs gait_features = true (the stance leg)"));
        }
        if self.train.is_empty() {
            return Err(invalid("train", "needs at least one training condition"));
        }
        for (split, conds) in [("train", &self.train), ("test", &self.test)] {
            for (i, c) in conds.iter().enumerate() {
                let name = format!("{split}[{i}]");
                c.terrain.validate(&format!("{name}.terrain"))?;
                if let Some(push) = &c.push {
                    if matches!(self.robot, RobotSpec::Swimmer(_)) {
                        return Err(invalid(
                            format!("{name}.push"),
                            "the swimmer cannot be pushed",
                        ));
                    }
                    push.validate(&format!("{name}.push"))?;
                    if push.at_step >= horizon {
                        return Err(invalid(
                            format!("{name}.push.at_step"),
                            format!("must be below the horizon {horizon}"),
                        ));
                    }
                }
                if matches!(self.robot, RobotSpec::Swimmer(_)) && c.terrain != TerrainSpec::Flat {
                    return Err(invalid(
                        format!("{name}.terrain"),
                        "the swimmer has no ground: use flat",
                    ));
                }
                let p = &c.initial;
                for (field, v) in [
                    ("position_std", p.position_std),
                    ("velocity_std", p.velocity_std),
                    ("spread_std", p.spread_std),
                ] {
                    if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                        return Err(invalid(
                            format!("{name}.initial.{field}"),
                            format!("must be in [0, 1], got {v}"),
                        ));
                    }
                }
            }
        }
        let s = &self.success;
        if !(s.min_height.is_finite() && s.max_torso_angle > 0.0 && s.max_torso_angle.is_finite()) {
            return Err(invalid("success", "min_height must be finite and max_torso_angle > 0"));
        }
        if !(0.0..=1.0).contains(&s.velocity_fraction) {
            return Err(invalid("success.velocity_fraction", "must be in [0, 1]"));
        }
        self.demo.validate()?;
        self.init.validate()?;
        Ok(())
    }
}

/// TOML parsing is only needed by callers holding config text; serde-based formats are the
/// caller's choice, so this crate parses through `toml` only when asked.
fn toml_from_str(text: &str) -> Result<TaskSpec> {
    toml::from_str(text).map_err(|e| SimError::Parse(e.to_string()))
}
