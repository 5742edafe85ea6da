//! [`TaskSpec`]: the serde description of a task (robot, conditions, horizon, cost,
//! demonstrations, initialization), and its validation.
//!
//! The initialization's settings ([`InitParams`], [`DemoPolicyParams`]) live here rather than
//! next to the code that uses them (`init`, `demo::demo_policy_data`): that code needs a built
//! task, and a task is described without it.
//!
//! A spec is what a run config names and what a worker receives; `TaskSpec::build` turns it
//! into a [`crate::Task`]. Every struct denies unknown fields, so a typo is an error, and
//! `validate` names the offending field.

use cgps_core::ilqg::IlqgParams;
use cgps_core::trajopt::TrajOptParams;
use serde::{Deserialize, Serialize};

use crate::cost::CostParams;
use crate::error::{Result, SimError, invalid};
use crate::push::PushSpec;
use crate::robots::{Robot, SwimmerParams, TaskPart, WalkerParams};
use crate::simbicon::SimbiconParams;
pub use crate::success::SuccessParams;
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

impl RobotSpec {
    /// The robot this spec names: the one place that turns `kind` into a [`Robot`].
    pub fn as_robot(&self) -> &dyn Robot {
        match self {
            RobotSpec::Swimmer(p) => p,
            RobotSpec::Walker(p) => p,
        }
    }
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
    /// Walker: start from a state of an example gait cycle, the one the demonstration
    /// controller reaches after this many steps of walking from the perturbed nominal state on
    /// the condition's ground, with no push. At most 10000. Default 0: the perturbed nominal
    /// state itself, standing still (and then left out of a resolved config, so that a config
    /// that does not use it resolves, and fingerprints, as if the field did not exist).
    #[serde(skip_serializing_if = "is_zero")]
    pub gait_steps: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Default for InitialPerturbation {
    fn default() -> Self {
        Self { seed: 0, position_std: 0.0, velocity_std: 0.0, spread_std: 0.0, gait_steps: 0 }
    }
}

/// The longest walk [`InitialPerturbation::gait_steps`] may ask for before a run starts.
pub const MAX_GAIT_STEPS: usize = 10_000;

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

/// Settings of the initialization (`crate::init`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitParams {
    /// iLQG settings (swimmer from rest, walker tracking). Default: core's defaults with at
    /// most 100 iterations.
    pub ilqg: IlqgParams,
    /// Settings of the conversion to q(τ) (finite differences, dynamics noise).
    pub traj_opt: TrajOptParams,
    /// Swimmer: amplitude of the initial travelling-wave torques, N·m. Default 1: small
    /// enough that the joints bend well inside their limits and iLQG grows the stroke from
    /// there; a larger wave lets iLQG's first steps from perturbed starts drive joints into
    /// their limits and torques onto the clamp, where the dynamics are not smooth and it
    /// stalls.
    pub wave_amplitude: f64,
    /// Swimmer: period of the initial travelling wave, s. Default 1.
    pub wave_period: f64,
    /// Walker: weight of ‖x_t − x_demo,t‖² in the tracking cost (state units⁻²). Default 1.
    pub tracking_state_weight: f64,
    /// Walker: weight of ‖u_t − u_demo,t‖² in the tracking cost, 1/(N·m)². Default 1e-3.
    pub tracking_action_weight: f64,
    /// Walker: fit the policy to the demonstration controller before the first iteration
    /// (`crate::demo::demo_policy_data`). Default none: the first fit starts from random
    /// weights.
    pub demo_policy: Option<DemoPolicyParams>,
}

impl Default for InitParams {
    fn default() -> Self {
        Self {
            ilqg: IlqgParams { max_iterations: 100, ..IlqgParams::default() },
            traj_opt: TrajOptParams::default(),
            wave_amplitude: 1.0,
            wave_period: 1.0,
            tracking_state_weight: 1.0,
            tracking_action_weight: 1e-3,
            demo_policy: None,
        }
    }
}

impl InitParams {
    /// Checks the weights and the core parameter structs.
    pub fn validate(&self) -> Result<()> {
        self.ilqg.validate()?;
        self.traj_opt.validate()?;
        if !(self.wave_amplitude.is_finite()
            && self.wave_amplitude > 0.0
            && self.wave_period.is_finite()
            && self.wave_period > 0.0)
        {
            return Err(invalid("init.wave_amplitude/wave_period", "must be finite and > 0"));
        }
        for (name, v) in [
            ("init.tracking_state_weight", self.tracking_state_weight),
            ("init.tracking_action_weight", self.tracking_action_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        if let Some(p) = &self.demo_policy {
            p.validate()?;
        }
        Ok(())
    }
}

/// Settings of the demonstration fit (`[task.init.demo_policy]`,
/// `crate::demo::demo_policy_data`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoPolicyParams {
    /// Standard deviation of the torque noise added to every joint during the rollouts, N·m.
    /// Default 30: the rollouts must spread far enough around the gait for the fit to see how
    /// the controller corrects a deviation (docs/sim.md has what smaller noise gives).
    pub noise_std: f64,
    /// Noisy rollouts per training condition (each as long as the horizon). Default 10.
    pub rollouts: usize,
    /// Seed of the noise. Default 0.
    pub seed: u64,
    /// L-BFGS iterations of the fit. Default 300.
    pub fit_iterations: u64,
    /// The standard deviation σπ of the fitted policy's actions, N·m: the fit's single group
    /// has A = σπ²·I, so the closed-form Σπ after the fit is σπ²·I. Default 30, the
    /// rollouts' noise. A q_i that follows the policy (`follow_policy`) draws its samples with
    /// this noise, and over the samples' spread the policy is far from its own linearization,
    /// so a small σπ makes the policy's KL from such a q_i large (docs/sim.md).
    pub policy_std: f64,
    /// Replace the tracked initial q_i by distributions that follow the fitted policy (its
    /// own linearization along its rollout, `cgps_core::trajopt::policy_distribution`), so
    /// that q and π agree from the start. Default false: the q_i track the demonstration.
    pub follow_policy: bool,
}

impl Default for DemoPolicyParams {
    fn default() -> Self {
        Self {
            noise_std: 30.0,
            policy_std: 30.0,
            rollouts: 10,
            seed: 0,
            fit_iterations: 300,
            follow_policy: false,
        }
    }
}

impl DemoPolicyParams {
    /// Checks: noise finite and ≥ 0, at least one rollout and one fit iteration.
    pub fn validate(&self) -> Result<()> {
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(invalid(
                "init.demo_policy.noise_std",
                format!("must be finite and >= 0, got {}", self.noise_std),
            ));
        }
        if !(self.policy_std.is_finite() && self.policy_std > 0.0) {
            return Err(invalid(
                "init.demo_policy.policy_std",
                format!("must be finite and > 0, got {}", self.policy_std),
            ));
        }
        if self.rollouts == 0 {
            return Err(invalid("init.demo_policy.rollouts", "must be at least 1"));
        }
        if self.fit_iterations == 0 {
            return Err(invalid("init.demo_policy.fit_iterations", "must be at least 1"));
        }
        Ok(())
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
    /// least 80% of the cost's 0.4 m/s target. The swimmer's iLQG gets up to 200 iterations:
    /// from rest it needs more than the walker's tracking to grow a stroke.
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
        self.dt.unwrap_or_else(|| self.robot.as_robot().default_dt())
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon.unwrap_or_else(|| self.robot.as_robot().default_horizon())
    }

    /// The cost parameters.
    pub fn cost(&self) -> CostParams {
        self.cost.clone().unwrap_or_else(|| self.robot.as_robot().default_cost())
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        let robot = self.robot.as_robot();
        let supports = |part, name: &str| robot.supports(part).map_err(|r| invalid(name, r));
        robot.validate()?;
        let dt = self.dt();
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            return Err(invalid("dt", format!("must be in (0, 0.1] s, got {dt}")));
        }
        let horizon = self.horizon();
        if !(2..=100_000).contains(&horizon) {
            return Err(invalid("horizon", format!("must be in 2..=100000, got {horizon}")));
        }
        self.cost().validate()?;
        if self.gait_features {
            supports(TaskPart::GaitFeatures, "gait_features")?;
        }
        if self.stance_frame {
            supports(TaskPart::StanceFrame, "stance_frame")?;
        }
        if self.init.demo_policy.is_some() {
            supports(TaskPart::DemoPolicy, "init.demo_policy")?;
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
                    supports(TaskPart::Push, &format!("{name}.push"))?;
                    push.validate(&format!("{name}.push"))?;
                    if push.at_step >= horizon {
                        return Err(invalid(
                            format!("{name}.push.at_step"),
                            format!("must be below the horizon {horizon}"),
                        ));
                    }
                }
                if c.terrain != TerrainSpec::Flat {
                    supports(TaskPart::Terrain, &format!("{name}.terrain"))?;
                }
                let p = &c.initial;
                if p.gait_steps > 0 {
                    supports(TaskPart::DemoPolicy, &format!("{name}.initial.gait_steps"))?;
                }
                if p.gait_steps > MAX_GAIT_STEPS {
                    return Err(invalid(
                        format!("{name}.initial.gait_steps"),
                        format!("must be at most {MAX_GAIT_STEPS}, got {}", p.gait_steps),
                    ));
                }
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
