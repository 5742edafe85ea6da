"""MuJoCo's `mjd_transitionFD` forward differences of the planar walker, per time step.

The matched cgps figures, from `cargo bench -p cgps-sim --bench linearize`: "walker forward FD,
1 thread, per step" (core's `linearize` with forward differences, ε = 1e-7: n + m + 1 = 25
steps per time step) and, for the step itself, "walker Markov step".

The model is walker.xml: cgps's walker in MJCF, n = 18, m = 6, dt = 0.01 s. The trajectory
is 200 steps of the walker standing on its feet under a PD controller that bends the knees
and sways the hips, so every step has ground contacts, as the bench's demo walk has. The
engines differ (MuJoCo's soft contacts against rapier2d's), so this compares the cost of a
linearization of the same robot, not of the same simulation.

`mjd_transitionFD(model, data, 1e-7, centered=0, A, B)` gives the 18×18 A and 18×6 B of one
step, from 1 + 18 + 6 = 25 steps (MuJoCo skips the stages a perturbation leaves unchanged);
the timed loops also write each time step's state and action into `data` from Python (cgps's
figures include writing the state into its world too).
"""

import argparse  # noqa: I001  (common first: it sets the thread counts before NumPy loads)
from pathlib import Path

import common
import mujoco
import numpy as np

STEPS = 200
EPSILON = 1e-7


# The PD controller of the trajectory, per joint (hip, knee, ankle of each leg): gains low
# enough for MuJoCo's explicit treatment of the controller at dt = 0.01 s on the light feet.
KP = np.array([300.0, 300.0, 60.0, 300.0, 300.0, 60.0])
KD = np.array([10.0, 10.0, 2.0, 10.0, 10.0, 2.0])
# Feet apart and flat: hip, knee, ankle of the left leg, then of the right.
STANCE = np.array([0.2, -0.2, 0.0, -0.2, -0.2, 0.4])
# The motion around it: 1 Hz, knees bending by up to 0.1 rad.
SWAY = np.array([0.05, -0.1, 0.05, 0.05, -0.1, 0.05])
# Feedback of the torso's angle and angular velocity on both hips, which keeps it upright.
TORSO_KP, TORSO_KD = 300.0, 30.0


def stance_trajectory(model, data):
    """States (qpos, qvel), actions and contact counts of a 200-step standing motion."""
    names = [f"{j}_{side}" for side in ("left", "right") for j in ("hip", "knee", "ankle")]
    joints = [model.joint(name).qposadr[0] for name in names]
    dofs = [model.joint(name).dofadr[0] for name in names]
    root_z, root_angle = model.joint("root_z").qposadr[0], model.joint("root_angle").qposadr[0]
    mujoco.mj_resetData(model, data)
    data.qpos[joints] = STANCE
    mujoco.mj_forward(model, data)
    # Lower the torso until the lower foot touches the ground.
    radius = model.geom("foot_left").size[0]
    lowest = min(data.geom(f"foot_{side}").xpos[2] for side in ("left", "right")) - radius
    data.qpos[root_z] -= lowest
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    states, actions, contacts = [], [], []
    for t in range(STEPS):
        target = STANCE + SWAY * np.sin(2.0 * np.pi * t * model.opt.timestep)
        u = KP * (target - data.qpos[joints]) - KD * data.qvel[dofs]
        u[[0, 3]] += TORSO_KP * data.qpos[root_angle] + TORSO_KD * data.qvel[root_angle]
        u = np.clip(u, low, high)
        states.append((data.qpos.copy(), data.qvel.copy()))
        actions.append(u)
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        contacts.append(data.ncon)
    return states, actions, contacts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=18, help="timed passes (default 18)")
    args = parser.parse_args()

    model = mujoco.MjModel.from_xml_path(str(Path(__file__).with_name("walker.xml")))
    data = mujoco.MjData(model)
    states, actions, contacts = stance_trajectory(model, data)
    n, m = 2 * model.nv + model.na, model.nu
    if (n, m) != (18, 6):
        raise SystemExit(f"walker.xml has n = {n}, m = {m}, expected 18, 6")
    if min(contacts) == 0:
        raise SystemExit("the walker left the ground: the trajectory must keep contacts")
    a = np.zeros((n, n))
    b = np.zeros((n, m))

    # The arrays of `data`, looked up once: each lookup makes a new NumPy view.
    qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl

    def set_state(t):
        qpos[:], qvel[:] = states[t]
        ctrl[:] = actions[t]

    def linearize_all():
        for t in range(STEPS):
            set_state(t)
            mujoco.mjd_transitionFD(model, data, EPSILON, 0, a, b, None, None)

    def step_all():
        for t in range(STEPS):
            set_state(t)
            mujoco.mj_step(model, data)

    print(
        f"mujoco {mujoco.__version__}, walker.xml, n = {n}, m = {m}, dt = {model.opt.timestep} s,"
        f" {STEPS} steps, {np.mean(contacts):.1f} contacts per step on average"
    )
    fd_times, step_times = [], []
    # Alternate the two measurements, as the cgps bench does, so that both see the same load.
    linearize_all()
    for _ in range(args.repeats):
        fd_times += common.time_runs(linearize_all, 1, warm_up=0)
        step_times += common.time_runs(step_all, 1, warm_up=0)
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)):
        raise SystemExit("mjd_transitionFD returned a non-finite A or B")
    common.report("mujoco mjd_transitionFD forward, per step", fd_times, STEPS, "us")
    common.report("mujoco mj_step, per step", step_times, STEPS, "us")


if __name__ == "__main__":
    main()
