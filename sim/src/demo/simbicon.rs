//! A SIMBICON-style walking controller (Yin, Loken & van de Panne 2007) for the 7-link walker:
//! a two-state machine per step, PD targets per state, and swing-hip feedback on the centre of
//! mass. Its rollouts are the walker's demonstrations.
//!
//! Per step, with stance leg s and swing leg w:
//! - state `Lift` (the first `lift_duration` s): swing knee bent, swing thigh driven forward;
//! - state `Strike` (until the swing foot touches the ground, or `max_step_duration`): swing
//!   knee extended for the foot strike; then the legs swap.
//!
//! Targets per state ([`PhaseTargets`]): the swing thigh's world angle
//! φ_w* = φ_0 + c_d d + c_v v, where d is the horizontal distance from the stance ankle to the
//! centre of mass and v the centre of mass's velocity (the balance feedback: a body ahead of
//! its foot, or moving fast, takes a longer step); knee and stance-ankle joint targets; the
//! swing foot's angle relative to the local ground slope. The torso's world angle is
//! controlled through the stance hip: τ_stance hip = −τ_torso − τ_swing hip (the hips'
//! reaction torques on the torso sum to τ_torso). Foot contact is sensed from the state by
//! forward kinematics against the known ground profile.
//!
//! Gains. The PD torques are computed once per 0.01 s control step from the state at its
//! start, so stiff gains make the discrete loop oscillate with period two. With hip, knee and
//! torso gains of 300/30 the controller still walked, but every hip and knee torque flipped
//! sign from one step to the next at ±100–150 N·m (rms |u_t+1 − u_t| 1.5 times rms |u|): a
//! demonstration that no smooth state-feedback policy can reproduce, and that DDP tracking
//! copied into the walker's initial trajectories. The defaults, 90/9, are the stiffest tried
//! (75–300) that both walk on the five test grounds and keep the torques smooth between the
//! state machine's switches (`sim/tests/demo.rs` checks both).

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::robots::RobotModel;
use crate::robots::walker::{joint, link};
use crate::terrain::Terrain;

/// The PD targets of one state of the machine, rad (joint angles are relative: the child
/// link's angle minus the parent's; the swing thigh is in the world frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseTargets {
    /// Base swing-thigh world angle φ_0 (positive forward).
    pub swing_hip: f64,
    /// Feedback gain on the stance-ankle-to-COM distance d, rad/m.
    pub c_d: f64,
    /// Feedback gain on the COM velocity v, rad·s/m.
    pub c_v: f64,
    /// Swing knee target (flexion negative).
    pub swing_knee: f64,
    /// Swing foot angle relative to the local ground slope (toes up positive); the swing ankle
    /// is driven to whatever joint angle gives it.
    pub swing_ankle: f64,
    /// Stance knee target.
    pub stance_knee: f64,
    /// Stance ankle target.
    pub stance_ankle: f64,
}

/// Gains and targets of the controller. Times in s, gains in N·m/rad and N·m·s/rad.
///
/// The structure (two states, world-frame torso and swing thigh, COM feedback on the swing
/// hip) and the gains are SIMBICON's; the targets started from its published walking gait
/// and were tuned by a seeded random search (`examples/tune_demo.rs`) for 10 s of walking on
/// flat ground and on eight seeded 10° terrains. The defaults walk at about 1 m/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimbiconParams {
    /// Duration of the `Lift` state. Default 0.253.
    pub lift_duration: f64,
    /// Longest step before the legs swap without a foot strike. Default 0.8.
    pub max_step_duration: f64,
    /// Targets of the `Lift` state. Default φ_0 = 0.231, c_d = 0.206, c_v = 0.347, swing knee
    /// −1.262, swing ankle 0.260 (relative to the ground slope), stance knee −0.115, stance
    /// ankle 0.074.
    pub lift: PhaseTargets,
    /// Targets of the `Strike` state. Default φ_0 = −0.037, c_d = 0.494, c_v = 0.133, swing
    /// knee −0.05, swing ankle 0.181, stance knee −0.224, stance ankle −0.185.
    pub strike: PhaseTargets,
    /// Torso world angle target (negative leans forward). Default −0.130.
    pub torso_angle: f64,
    /// Hip PD stiffness (swing thigh in the world frame). Default 90 (see the gains note above).
    pub kp_hip: f64,
    /// Hip damping gain. Default 9.
    pub kd_hip: f64,
    /// Knee stiffness. Default 90.
    pub kp_knee: f64,
    /// Knee damping gain. Default 9.
    pub kd_knee: f64,
    /// Ankle stiffness. Default 50.5.
    pub kp_ankle: f64,
    /// Ankle damping gain. Default 4.
    pub kd_ankle: f64,
    /// Torso stiffness (world frame, through the stance hip). Default 90.
    pub kp_torso: f64,
    /// Torso damping gain. Default 9.
    pub kd_torso: f64,
    /// A foot touches the ground when its lowest point is within this of the ground, m.
    /// Default 0.01.
    pub contact_distance: f64,
}

impl Default for SimbiconParams {
    fn default() -> Self {
        Self {
            lift_duration: 0.253,
            max_step_duration: 0.8,
            lift: PhaseTargets {
                swing_hip: 0.231,
                c_d: 0.206,
                c_v: 0.347,
                swing_knee: -1.262,
                swing_ankle: 0.260,
                stance_knee: -0.115,
                stance_ankle: 0.074,
            },
            strike: PhaseTargets {
                swing_hip: -0.037,
                c_d: 0.494,
                c_v: 0.133,
                swing_knee: -0.05,
                swing_ankle: 0.181,
                stance_knee: -0.224,
                stance_ankle: -0.185,
            },
            torso_angle: -0.130,
            kp_hip: 90.0,
            kd_hip: 9.0,
            kp_knee: 90.0,
            kd_knee: 9.0,
            kp_ankle: 50.5,
            kd_ankle: 4.0,
            kp_torso: 90.0,
            kd_torso: 9.0,
            contact_distance: 0.01,
        }
    }
}

impl SimbiconParams {
    /// Checks that durations and gains are positive and finite.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("demo.lift_duration", self.lift_duration),
            ("demo.max_step_duration", self.max_step_duration),
            ("demo.kp_hip", self.kp_hip),
            ("demo.kp_knee", self.kp_knee),
            ("demo.kp_ankle", self.kp_ankle),
            ("demo.kp_torso", self.kp_torso),
            ("demo.contact_distance", self.contact_distance),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, format!("must be finite and > 0, got {v}")));
            }
        }
        for (name, v) in [
            ("demo.kd_hip", self.kd_hip),
            ("demo.kd_knee", self.kd_knee),
            ("demo.kd_ankle", self.kd_ankle),
            ("demo.kd_torso", self.kd_torso),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        for (name, p) in [("demo.lift", &self.lift), ("demo.strike", &self.strike)] {
            let v = [
                p.swing_hip,
                p.c_d,
                p.c_v,
                p.swing_knee,
                p.swing_ankle,
                p.stance_knee,
                p.stance_ankle,
            ];
            if v.iter().any(|v| !v.is_finite()) {
                return Err(invalid(name, "targets and feedback gains must be finite"));
            }
        }
        if !self.torso_angle.is_finite() {
            return Err(invalid("demo.torso_angle", "must be finite"));
        }
        if self.max_step_duration <= self.lift_duration {
            return Err(invalid("demo.max_step_duration", "must exceed lift_duration"));
        }
        Ok(())
    }
}

/// The state of the controller's state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Swing knee bent, for `lift_duration`.
    Lift,
    /// Swing knee extended, until the swing foot strikes.
    Strike,
}

/// The controller, with its state machine. One call of [`Simbicon::action`] per time step.
#[derive(Debug, Clone)]
pub struct Simbicon {
    params: SimbiconParams,
    model: RobotModel,
    terrain: Terrain,
    dt: f64,
    stance: usize,
    phase: Phase,
    phase_time: f64,
    step_time: f64,
    steps: usize,
}

impl Simbicon {
    /// A controller starting with leg 0 in stance (the front leg of the nominal double stance)
    /// at the beginning of a step.
    pub fn new(
        params: SimbiconParams,
        model: RobotModel,
        terrain: Terrain,
        dt: f64,
    ) -> Result<Self> {
        params.validate()?;
        if model.name != "walker" || model.state_dim() != 18 {
            return Err(invalid("demo", "the SIMBICON controller drives the 7-link walker only"));
        }
        Ok(Self {
            params,
            model,
            terrain,
            dt,
            stance: 0,
            phase: Phase::Lift,
            phase_time: 0.0,
            step_time: 0.0,
            steps: 0,
        })
    }

    /// The current stance leg (0 or 1).
    pub fn stance(&self) -> usize {
        self.stance
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// How many steps (leg swaps) have been taken.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Height of a foot's lowest point above the ground below it, m.
    fn foot_clearance(&self, x: &[f64], leg: usize) -> f64 {
        let poses = self.model.link_poses(&x[..9]);
        let f = link::foot(leg);
        let (a, b) = self.model.link_segment(f, &poses[f]);
        let r = self.model.links[f].radius;
        (a.y - self.terrain.height(a.x)).min(b.y - self.terrain.height(b.x)) - r
    }

    /// Advances the state machine by one time step given the state x_t, and returns the
    /// torques u_t (clamped to the torque limits).
    pub fn action(&mut self, x: &DVector<f64>) -> DVector<f64> {
        let x = x.as_slice();
        self.advance(x);
        let p = &self.params;
        let (s, w) = (self.stance, 1 - self.stance);
        let q = |j: usize| x[3 + j];
        let qd = |j: usize| x[12 + j];
        let (torso, torso_w) = (x[2], x[11]);
        let com = self.model.center_of_mass(&x[..9]);
        let com_v = self.model.center_of_mass_velocity(x);
        let poses = self.model.link_poses(&x[..9]);
        let ankle =
            poses[link::shin(s)].point([0.0, -self.model.links[link::shin(s)].length / 2.0]);
        let d = com.x - ankle.x;
        let mut u = DVector::zeros(6);

        let targets = match self.phase {
            Phase::Lift => &p.lift,
            Phase::Strike => &p.strike,
        };
        // Swing hip: thigh world angle φ = torso + hip.
        let phi_target = targets.swing_hip + targets.c_d * d + targets.c_v * com_v.x;
        let phi = torso + q(joint::hip(w));
        let phi_d = torso_w + qd(joint::hip(w));
        let tau_swing = p.kp_hip * (phi_target - phi) - p.kd_hip * phi_d;
        u[joint::hip(w)] = tau_swing;

        // Torso through the stance hip.
        let tau_torso = p.kp_torso * (p.torso_angle - torso) - p.kd_torso * torso_w;
        u[joint::hip(s)] = -tau_torso - tau_swing;

        let pd = |j: usize, target: f64, kp: f64, kd: f64| kp * (target - q(j)) - kd * qd(j);
        u[joint::knee(w)] = pd(joint::knee(w), targets.swing_knee, p.kp_knee, p.kd_knee);
        u[joint::knee(s)] = pd(joint::knee(s), targets.stance_knee, p.kp_knee, p.kd_knee);
        // The swing foot is aimed in the world frame, relative to the local ground slope, so
        // that it lands flat on uphill and downhill segments instead of toe or heel first.
        let f = link::foot(w);
        let slope = self.terrain.slope(poses[f].position.x).atan();
        let shin_angle = torso + q(joint::hip(w)) + q(joint::knee(w));
        let swing_ankle = slope + targets.swing_ankle - shin_angle;
        u[joint::ankle(w)] = pd(joint::ankle(w), swing_ankle, p.kp_ankle, p.kd_ankle);
        u[joint::ankle(s)] = pd(joint::ankle(s), targets.stance_ankle, p.kp_ankle, p.kd_ankle);
        for (k, j) in self.model.joints.iter().enumerate() {
            u[k] = u[k].clamp(-j.torque_limit, j.torque_limit);
        }
        u
    }

    fn advance(&mut self, x: &[f64]) {
        self.phase_time += self.dt;
        self.step_time += self.dt;
        match self.phase {
            Phase::Lift if self.phase_time >= self.params.lift_duration => {
                self.phase = Phase::Strike;
                self.phase_time = 0.0;
            }
            Phase::Strike => {
                let swing = 1 - self.stance;
                let struck = self.foot_clearance(x, swing) < self.params.contact_distance;
                if struck || self.step_time >= self.params.max_step_duration {
                    self.stance = swing;
                    self.phase = Phase::Lift;
                    self.phase_time = 0.0;
                    self.step_time = 0.0;
                    self.steps += 1;
                }
            }
            Phase::Lift => {}
        }
    }
}
