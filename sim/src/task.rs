//! [`Task`]: a built [`TaskSpec`] — the dynamics, cost and p(x_1) of every condition — as a
//! `cgps_core::Problem`, with its success test.

use cgps_core::policy::Mirror;
use cgps_core::{Condition, InitialState, Problem, Split};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::cost::TaskCost;
use crate::dynamics::RobotDynamics;
use crate::error::{Result, SimError};
use crate::robots::{Robot, RobotModel, root};
use crate::simbicon::Simbicon;
use crate::spec::{ConditionSpec, TaskSpec};

/// One built condition.
struct BuiltCondition {
    dynamics: RobotDynamics,
    cost: TaskCost,
    initial: InitialState,
}

/// A task ready to run: every condition's dynamics, cost and initial-state distribution.
pub struct Task {
    spec: TaskSpec,
    model: RobotModel,
    train: Vec<BuiltCondition>,
    test: Vec<BuiltCondition>,
}

/// The outcome of [`Task::success`] for one rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuccessReport {
    /// Whether the rollout met every threshold.
    pub success: bool,
    /// (x_root(end) − x_root(start)) / duration, m/s.
    pub mean_forward_velocity: f64,
    /// Walker: whether the torso went below the height threshold or beyond the angle bound at
    /// some step. Always false for the swimmer.
    pub fell: bool,
    /// The first step whose state failed the fall test, when it fell.
    pub fell_at_step: Option<usize>,
    /// Lowest torso height above the ground over the rollout, m.
    pub min_height: f64,
    /// Largest |root angle| over the rollout, rad.
    pub max_abs_angle: f64,
    /// Mean cost per time step over the rollout.
    pub mean_cost: f64,
}

impl TaskSpec {
    /// Validates the spec and builds every condition.
    pub fn build(&self) -> Result<Task> {
        self.validate()?;
        let model = self.robot.as_robot().model();
        let build = |c: &ConditionSpec| -> Result<BuiltCondition> {
            let terrain = c.terrain.build();
            let mut dynamics =
                RobotDynamics::new(model.clone(), terrain.clone(), c.push, self.dt())?;
            if self.gait_features {
                dynamics = dynamics.with_gait_features(self.demo.clone())?;
            }
            let n = cgps_core::Dynamics::state_dim(&dynamics);
            let cost = TaskCost::new(self.cost(), model.state_dim(), model.action_dim(), terrain)
                .with_state_dim(n);
            let initial = self.initial_state(c, &dynamics)?;
            Ok(BuiltCondition { dynamics, cost, initial })
        };
        let train = self.train.iter().map(build).collect::<Result<Vec<_>>>()?;
        let test = self.test.iter().map(build).collect::<Result<Vec<_>>>()?;
        Ok(Task { spec: self.clone(), model, train, test })
    }

    /// The robot's nominal initial state ([`Robot::nominal_state`]): the swimmer straight and
    /// at rest; the walker at rest in a double stance (leg 0 ahead, leg 1 behind, feet flat on
    /// flat ground).
    pub fn nominal_initial_state(&self) -> DVector<f64> {
        self.robot.as_robot().nominal_state()
    }

    /// p(x_1) of condition `c`: the perturbed nominal state, where the robot would stand on
    /// the condition's ground ([`Robot::stand`]), walked on by the demonstration for
    /// `gait_steps` steps if asked, with a diagonal spread. With gait
    /// features the mean's features are read from its physical part and get no spread (a
    /// sample's features are the mean's until the first step recomputes them).
    fn initial_state(&self, c: &ConditionSpec, dynamics: &RobotDynamics) -> Result<InitialState> {
        let mut mean = self.nominal_initial_state();
        let n = mean.len();
        let p = &c.initial;
        let mut rng = ChaCha12Rng::seed_from_u64(p.seed ^ 0x696e_6974_6961_6c00);
        for i in 1..n {
            let std = if i < n / 2 { p.position_std } else { p.velocity_std };
            let z: f64 = StandardNormal.sample(&mut rng);
            mean[i] += std * z;
        }
        self.robot.as_robot().stand(&mut mean, dynamics.model(), dynamics.terrain());
        let mut mean = dynamics.observe(mean.as_slice());
        if p.gait_steps > 0 {
            let walking = dynamics.without_push();
            let mut controller = Simbicon::new(
                self.demo.clone(),
                dynamics.model().clone(),
                dynamics.terrain().clone(),
            )?;
            for t in 0..p.gait_steps {
                let u = controller.action(&mean);
                mean = walking.try_step(t, &mean, &u)?;
            }
        }
        let mut cov = DMatrix::zeros(mean.len(), mean.len());
        for i in 1..n {
            cov[(i, i)] = p.spread_std * p.spread_std;
        }
        Ok(InitialState::new(mean, cov)?)
    }
}

impl Task {
    /// The spec this task was built from.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// The robot.
    pub fn robot(&self) -> &dyn Robot {
        self.spec.robot.as_robot()
    }

    /// The robot's kinematic description.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The time step, s.
    pub fn dt(&self) -> f64 {
        self.spec.dt()
    }

    fn conditions(&self, split: Split) -> &[BuiltCondition] {
        match split {
            Split::Train => &self.train,
            Split::Test => &self.test,
        }
    }

    fn get(&self, split: Split, i: usize) -> Result<&BuiltCondition> {
        let conds = self.conditions(split);
        conds.get(i).ok_or_else(|| SimError::InvalidParameter {
            name: "condition".into(),
            reason: format!("{split:?} condition {i} does not exist (there are {})", conds.len()),
        })
    }

    /// The dynamics of condition `i` of `split`.
    pub fn dynamics(&self, split: Split, i: usize) -> Result<&RobotDynamics> {
        Ok(&self.get(split, i)?.dynamics)
    }

    /// The cost of condition `i` of `split`.
    pub fn cost(&self, split: Split, i: usize) -> Result<&TaskCost> {
        Ok(&self.get(split, i)?.cost)
    }

    /// p(x_1) of condition `i` of `split`.
    pub fn initial(&self, split: Split, i: usize) -> Result<&InitialState> {
        Ok(&self.get(split, i)?.initial)
    }

    /// The state indices the policy sees: all but the leading coordinates the task does not
    /// depend on ([`Robot::invariant_coordinates`]: root x for the walker, root x and y for the
    /// swimmer). A policy that saw its absolute position would have to learn that invariance
    /// from data.
    ///
    /// With `stance_frame` the stance-leg feature is left out too: it selects the frame
    /// ([`Self::policy_mirror`]), and in that frame the stance leg is always the first.
    pub fn policy_inputs(&self) -> Vec<usize> {
        let first = self.robot().invariant_coordinates();
        let stance = self.stance_feature();
        (first..Problem::state_dim(self)).filter(|&i| Some(i) != stance).collect()
    }

    /// With `[task] stance_frame`, the policy's mirror: where the stance-leg feature is +1
    /// (leg 1 stands), the network sees the two legs' joint angles and velocities swapped and
    /// its torques are swapped back, so it always sees the stance leg first. None otherwise.
    pub fn policy_mirror(&self) -> Option<Mirror> {
        let switch = self.stance_feature()?;
        self.robot().stance_mirror(switch, Problem::state_dim(self))
    }

    /// The index of the stance-leg feature when the policy sees the stance frame.
    fn stance_feature(&self) -> Option<usize> {
        self.spec.stance_frame.then(|| self.model.state_dim())
    }

    /// Whether a rollout `xs` (T states, with actions `us`) of condition `i` of `split`
    /// succeeded, with the thresholds of `TaskSpec::success`: it did not fall ([`Robot::fell`];
    /// the walker's torso centre stays at least `min_height` above the ground below it and
    /// |torso angle| ≤ `max_torso_angle` at every step, the swimmer cannot fall), and the mean
    /// forward velocity is at least `velocity_fraction` × the cost's target velocity.
    pub fn success(
        &self,
        split: Split,
        i: usize,
        xs: &[DVector<f64>],
        us: &[DVector<f64>],
    ) -> Result<SuccessReport> {
        let cond = self.get(split, i)?;
        let (n, m) = (Problem::state_dim(self), self.model.action_dim());
        if xs.len() < 2 {
            return Err(SimError::DimensionMismatch {
                what: "xs (number of states)".into(),
                expected: 2,
                got: xs.len(),
            });
        }
        for (t, x) in xs.iter().enumerate() {
            if x.len() != n {
                return Err(SimError::DimensionMismatch {
                    what: format!("xs[{t}]"),
                    expected: n,
                    got: x.len(),
                });
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(SimError::NonFinite { what: "xs".into(), t });
            }
        }
        for (t, u) in us.iter().enumerate() {
            if u.len() != m {
                return Err(SimError::DimensionMismatch {
                    what: format!("us[{t}]"),
                    expected: m,
                    got: u.len(),
                });
            }
        }
        let s = &self.spec.success;
        let duration = (xs.len() - 1) as f64 * self.dt();
        let mean_forward_velocity = (xs[xs.len() - 1][root::X] - xs[0][root::X]) / duration;
        let min_height =
            xs.iter().map(|x| cond.cost.height_above_ground(x)).fold(f64::INFINITY, f64::min);
        let max_abs_angle = xs.iter().map(|x| x[root::ANGLE].abs()).fold(0.0, f64::max);
        let fell = self.robot().fell(min_height, max_abs_angle, s);
        let fell_at_step = xs.iter().position(|x| {
            self.robot().fell(cond.cost.height_above_ground(x), x[root::ANGLE].abs(), s)
        });
        let target = cond.cost.params().target_velocity;
        let fast_enough = mean_forward_velocity >= s.velocity_fraction * target;
        let mean_cost = if us.is_empty() {
            0.0
        } else {
            use cgps_core::Cost as _;
            xs.iter().zip(us).enumerate().map(|(t, (x, u))| cond.cost.value(t, x, u)).sum::<f64>()
                / us.len() as f64
        };
        Ok(SuccessReport {
            success: !fell && fast_enough,
            mean_forward_velocity,
            fell,
            fell_at_step,
            min_height,
            max_abs_angle,
            mean_cost,
        })
    }
}

impl Problem for Task {
    /// The state dimension of the dynamics (every condition's is the same; a spec has at
    /// least one training condition): 2 × dofs, plus the gait features if the spec asks for
    /// them.
    fn state_dim(&self) -> usize {
        cgps_core::Dynamics::state_dim(&self.train[0].dynamics)
    }

    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }

    fn horizon(&self) -> usize {
        self.spec.horizon()
    }

    fn num_conditions(&self, split: Split) -> usize {
        self.conditions(split).len()
    }

    /// Panics if `i >= num_conditions(split)` (the trait's contract); use [`Task::dynamics`]
    /// and friends for a checked lookup.
    fn condition(&self, split: Split, i: usize) -> Condition<'_> {
        let c = &self.conditions(split)[i];
        Condition { dynamics: &c.dynamics, cost: &c.cost, initial: &c.initial }
    }
}
