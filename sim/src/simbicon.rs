//! A SIMBICON-style walking controller (Yin, Loken & van de Panne 2007) for the 7-link walker:
//! two sets of PD targets per step, blended by how far the step has gone, and swing-hip
//! feedback on the centre of mass. Its rollouts are the walker's demonstrations.
//!
//! The controller is a function of the state, u = g(x): a policy π(u|x) is fitted to its
//! rollouts, and cannot reproduce torques that depend on anything the state does not hold.
//! SIMBICON's state machine does: a timed `Lift` state and a remembered stance leg. Here both
//! are read from x, by forward kinematics against the known ground profile
//! ([`Simbicon::gait`]); docs/sim.md has how much better a small network fits this controller
//! than the timed machine:
//! - stance leg s: of the feet within `contact_distance` of the ground, the one nearer
//!   ξ − b, with ξ = p_com + τ v_com the capture point (x components) and b =
//!   `capture_offset`; with neither foot down, the lower one. A swing foot that comes down
//!   ahead of a body moving forward takes the stance when it touches (SIMBICON's foot
//!   strike), a body falling backward stands on its back foot, and a walker at rest between
//!   its feet stands on the back one and falls forward into its first step;
//! - Lift→Strike: the targets are (1 − α) `lift` + α `strike`, with α a smoothstep of the
//!   distance |ξ − p_stance ankle| between `strike_distance` ∓ `blend_width`/2: the swing knee
//!   is bent and the thigh driven forward while the capture point is over the stance foot,
//!   and the knee extends for the strike as the capture point leaves it, ahead or behind.
//!   The blend keeps the torques continuous within a step; they jump only where the stance
//!   leg changes.
//!
//! Targets ([`PhaseTargets`]): the swing thigh's world angle
//! φ_w* = φ_0 + c_d d + c_v v, where d is the horizontal distance from the stance ankle to the
//! centre of mass and v the centre of mass's velocity (the balance feedback: a body ahead of
//! its foot, or moving fast, takes a longer step); knee and stance-ankle joint targets; the
//! swing foot's angle relative to the local ground slope. The torso's world angle is
//! controlled through the stance hip: τ_stance hip = −τ_torso − τ_swing hip (the hips'
//! reaction torques on the torso sum to τ_torso).
//!
//! Gains. The PD torques are computed once per control step from the state at its start, so
//! stiff gains make the discrete loop oscillate with period two: the torques then flip sign
//! from one step to the next, a demonstration that no smooth state-feedback policy can
//! reproduce and that DDP tracking copies into the walker's initial trajectories. The default
//! gains are the stiffest that both walk on the test grounds and keep the torques smooth
//! between the stance leg's changes (`sim/tests/demo.rs` checks both, and that the torques are
//! a function of the state; docs/sim.md has the gains tried).

use nalgebra::{DVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::robots::walker::{self, JOINTS, joint, link, state};
use crate::robots::{LinkPose, RobotModel};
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

impl PhaseTargets {
    /// The targets (1 − α)·self + α·other, field by field.
    pub fn blend(&self, other: &Self, alpha: f64) -> Self {
        let mix = |a: f64, b: f64| a + alpha * (b - a);
        Self {
            swing_hip: mix(self.swing_hip, other.swing_hip),
            c_d: mix(self.c_d, other.c_d),
            c_v: mix(self.c_v, other.c_v),
            swing_knee: mix(self.swing_knee, other.swing_knee),
            swing_ankle: mix(self.swing_ankle, other.swing_ankle),
            stance_knee: mix(self.stance_knee, other.stance_knee),
            stance_ankle: mix(self.stance_ankle, other.stance_ankle),
        }
    }
}

/// Gains and targets of the controller. Times in s, gains in N·m/rad and N·m·s/rad.
///
/// The structure (two target sets, world-frame torso and swing thigh, COM feedback on the
/// swing hip) and the gains are SIMBICON's. The targets, `strike_distance`, `blend_width` and
/// `capture_time` come from the seeded random search of `examples/tune_demo.rs` and a local
/// search around its result (docs/sim.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimbiconParams {
    /// Horizontal distance |ξ − p_stance ankle| from the stance ankle to the capture point at
    /// the middle of the Lift→Strike blend, m. Default 0.6.
    pub strike_distance: f64,
    /// Width of the Lift→Strike blend in that distance, m: `Lift` below
    /// strike_distance − blend_width/2, `Strike` above strike_distance + blend_width/2, a
    /// smoothstep between. Default 0.093.
    pub blend_width: f64,
    /// Targets of the `Lift` state. Default φ_0 = 0.383, c_d = 0.461, c_v = 0.171, swing knee
    /// −1.5, swing ankle 0.271 (relative to the ground slope), stance knee −0.29, stance
    /// ankle 0.099.
    pub lift: PhaseTargets,
    /// Targets of the `Strike` state. Default φ_0 = −0.199, c_d = 0.34, c_v = 0.007, swing
    /// knee −0.05, swing ankle 0.012, stance knee −0.01, stance ankle 0.065.
    pub strike: PhaseTargets,
    /// Torso world angle target (negative leans forward). Default −0.032.
    pub torso_angle: f64,
    /// Hip PD stiffness (swing thigh in the world frame). Default 90 (see the module's note on
    /// gains).
    pub kp_hip: f64,
    /// Hip damping gain. Default 9.
    pub kd_hip: f64,
    /// Knee stiffness. Default 90.
    pub kp_knee: f64,
    /// Knee damping gain. Default 9.
    pub kd_knee: f64,
    /// Ankle stiffness. Default 88.3.
    pub kp_ankle: f64,
    /// Ankle damping gain. Default 4.
    pub kd_ankle: f64,
    /// Torso stiffness (world frame, through the stance hip). Default 90.
    pub kp_torso: f64,
    /// Torso damping gain. Default 9.
    pub kd_torso: f64,
    /// Horizon τ of the capture point ξ = p_com + τ v_com that picks the stance foot in double
    /// support and the Lift→Strike blend, s. Default 0.074.
    pub capture_time: f64,
    /// In double support the stance foot is the one nearer ξ − capture_offset, m: the front
    /// foot takes the stance once the capture point is this far ahead of the midpoint of the
    /// ankles, so that a walker at rest between its feet stands on the back one and falls
    /// forward. Default 0.064.
    pub capture_offset: f64,
    /// A foot touches the ground when its lowest point is within this of the ground, m.
    /// Default 0.01.
    pub contact_distance: f64,
    /// If set, the swing ankle's torque is not its PD's but this value minus the stance
    /// ankle's torque (after the limits), N·m: the two ankle torques always sum to it, so the
    /// torques stay in one fixed 5-dimensional affine subspace, the kind a policy with 5
    /// hidden units can act in. Default none (docs/sim.md, "Why 5 units fall").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ankle_torque_sum: Option<f64>,
}

impl Default for SimbiconParams {
    fn default() -> Self {
        Self {
            strike_distance: 0.6,
            blend_width: 0.093,
            lift: PhaseTargets {
                swing_hip: 0.383,
                c_d: 0.461,
                c_v: 0.171,
                swing_knee: -1.5,
                swing_ankle: 0.271,
                stance_knee: -0.29,
                stance_ankle: 0.099,
            },
            strike: PhaseTargets {
                swing_hip: -0.199,
                c_d: 0.34,
                c_v: 0.007,
                swing_knee: -0.05,
                swing_ankle: 0.012,
                stance_knee: -0.01,
                stance_ankle: 0.065,
            },
            torso_angle: -0.032,
            kp_hip: 90.0,
            kd_hip: 9.0,
            kp_knee: 90.0,
            kd_knee: 9.0,
            kp_ankle: 88.3,
            kd_ankle: 4.0,
            kp_torso: 90.0,
            kd_torso: 9.0,
            capture_time: 0.074,
            capture_offset: 0.064,
            contact_distance: 0.01,
            ankle_torque_sum: None,
        }
    }
}

impl SimbiconParams {
    /// Checks that durations and gains are positive and finite.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("demo.blend_width", self.blend_width),
            ("demo.kp_hip", self.kp_hip),
            ("demo.kp_knee", self.kp_knee),
            ("demo.kp_ankle", self.kp_ankle),
            ("demo.kp_torso", self.kp_torso),
            ("demo.contact_distance", self.contact_distance),
            ("demo.capture_time", self.capture_time),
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
        for (name, v) in [
            ("demo.torso_angle", self.torso_angle),
            ("demo.strike_distance", self.strike_distance),
            ("demo.capture_offset", self.capture_offset),
            ("demo.ankle_torque_sum", self.ankle_torque_sum.unwrap_or(0.0)),
        ] {
            if !v.is_finite() {
                return Err(invalid(name, "must be finite"));
            }
        }
        Ok(())
    }
}

/// What the controller reads from a state: which leg stands and how far the step is through
/// the Lift→Strike blend. A function of x alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// The stance leg s (0 or 1); the other is the swing leg w.
    pub stance: usize,
    /// Horizontal distance d from the stance ankle to the centre of mass, m.
    pub d: f64,
    /// Weight α ∈ [0, 1] of the `Strike` targets (0: `Lift`), a smoothstep of the distance
    /// |ξ − p_stance ankle| from the stance ankle to the capture point.
    pub strike: f64,
}

impl Gait {
    /// The gait as policy inputs (`[task] gait_features`): the stance leg as −1 (leg 0) or +1
    /// (leg 1), the Strike weight α, and d.
    pub fn features(&self) -> [f64; 3] {
        [if self.stance == 0 { -1.0 } else { 1.0 }, self.strike, self.d]
    }
}

/// The controller. Its torques are a function of the state: [`Simbicon::gait`] reads the
/// stance leg and the Lift→Strike weight from x, and [`Simbicon::action`] keeps no memory
/// but a count of the leg swaps it has seen.
#[derive(Debug, Clone)]
pub struct Simbicon {
    params: SimbiconParams,
    model: RobotModel,
    terrain: Terrain,
    last_stance: Option<usize>,
    steps: usize,
}

impl Simbicon {
    /// A controller for the walker on `terrain`.
    pub fn new(params: SimbiconParams, model: RobotModel, terrain: Terrain) -> Result<Self> {
        params.validate()?;
        if model.name != "walker" || model.state_dim() != state::DIM {
            return Err(invalid("demo", "the SIMBICON controller drives the 7-link walker only"));
        }
        Ok(Self { params, model, terrain, last_stance: None, steps: 0 })
    }

    /// How many steps (changes of the stance leg between successive calls of
    /// [`Simbicon::action`]) have been taken. It does not affect the torques.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Ankle position of leg `leg`, m.
    fn ankle(&self, poses: &[LinkPose], leg: usize) -> Vector2<f64> {
        let shin = link::shin(leg);
        poses[shin].point([0.0, -self.model.links[shin].length / 2.0])
    }

    /// Reads the gait from the state x (see the module documentation).
    ///
    /// Stance leg: of the feet whose lowest point is within `contact_distance` of the
    /// ground, the one whose ankle is nearer ξ − `capture_offset`, where ξ = p_com + τ v_com
    /// is the capture point (x components, τ = `capture_time`); with neither foot down, the
    /// lower one.
    pub fn gait(&self, x: &DVector<f64>) -> Gait {
        let x = x.as_slice();
        let p = &self.params;
        let poses = self.model.link_poses(&x[..state::DOFS]);
        let com = self.model.center_of_mass(&x[..state::DOFS]);
        let xi = com.x + p.capture_time * self.model.center_of_mass_velocity(x).x;
        let clearance =
            [0, 1].map(|leg| walker::foot_clearance(&self.model, &self.terrain, &poses, leg));
        let reach = |leg: usize| (self.ankle(&poses, leg).x - (xi - p.capture_offset)).abs();
        let down = clearance.map(|c| c < p.contact_distance);
        let stance = match down {
            [true, true] => usize::from(reach(1) < reach(0)),
            [true, false] => 0,
            [false, true] => 1,
            [false, false] => usize::from(clearance[1] < clearance[0]),
        };
        let d = com.x - self.ankle(&poses, stance).x;
        // The swing foot comes down once the capture point has left the stance foot, ahead
        // (the end of a step) or behind (a body falling back needs a foot behind it).
        let reach = (xi - self.ankle(&poses, stance).x).abs();
        let r = ((reach - p.strike_distance) / p.blend_width + 0.5).clamp(0.0, 1.0);
        Gait { stance, d, strike: r * r * (3.0 - 2.0 * r) }
    }

    /// The torques u = g(x) (clamped to the torque limits) for the state x; counts a step when
    /// the stance leg differs from the previous call's.
    pub fn action(&mut self, x: &DVector<f64>) -> DVector<f64> {
        let gait = self.gait(x);
        if self.last_stance.is_some_and(|s| s != gait.stance) {
            self.steps += 1;
        }
        self.last_stance = Some(gait.stance);
        self.torques(x, &gait)
    }

    /// The torques for the state x and the gait read from it.
    fn torques(&self, x: &DVector<f64>, gait: &Gait) -> DVector<f64> {
        let x = x.as_slice();
        let p = &self.params;
        let (s, w) = (gait.stance, 1 - gait.stance);
        let q = |j: usize| x[state::angle(j)];
        let qd = |j: usize| x[state::velocity(j)];
        let (torso, torso_w) = (x[state::TORSO_ANGLE], x[state::TORSO_ANGULAR_VELOCITY]);
        let com_v = self.model.center_of_mass_velocity(x);
        let poses = self.model.link_poses(&x[..state::DOFS]);
        let targets = p.lift.blend(&p.strike, gait.strike);
        let mut u = DVector::zeros(JOINTS);

        // Swing hip: thigh world angle φ = torso + hip.
        let phi_target = targets.swing_hip + targets.c_d * gait.d + targets.c_v * com_v.x;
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
        if let Some(sum) = p.ankle_torque_sum {
            u[joint::ankle(w)] = sum - u[joint::ankle(s)];
        }
        u
    }
}
