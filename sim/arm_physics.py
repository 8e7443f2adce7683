"""The bowing arm's physics: the violinist's right arm (bow in hand) cut out of the MJCF body and
hung from a mocap mount, its simulation step, joint limits and position actuators.

- :func:`build_arm_model`: the body's thorax (with the violin and the right arm, bow in hand)
  cut out of ``violinist.xml`` with MjSpec and attached to a mocap body ``mount`` placed at the
  right shoulder; 7 hinge joints with the body's ranges, damping and position actuators (the
  bow hand's grip joints are left out: the bow stays as the grip is drawn).
- :class:`ArmSim`: one model + data with the few operations a rollout needs (state, mount,
  one control step of :data:`SUBSTEPS` physics steps, points in the mount frame, the
  actuators' range), shared by every task, the environment, the IK baseline and the rollouts.
- :func:`mount_from_skeleton`, :func:`mount_rotations`: mount poses (shoulder position +
  thorax orientation) read off a skeleton (T, 15, 3), and their rotation matrices.
- :func:`home_arm_qpos`, :func:`initial_arm_qpos`, :func:`ik_plan`: arm poses from the body's
  home keyframe and, by damped least squares, for elbow and wrist targets.

Rates: physics 1/600 s, 20 substeps per control step = one skeleton frame (1/30 s). Positions
relative to the right shoulder are expressed in the mount (thorax) frame.
"""

from __future__ import annotations

import warnings as _warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

import violinist.assets
from violinist.models.errors import SkeletonError, ViolinistError
from violinist.models.skeleton import JOINT_INDEX, SkeletonSequence, as_joints
from violinist.sim.body import MODEL_FILE, PHYSICS_TIMESTEP, RIGHT_ARM_JOINTS, BodyScale, Violinist
from violinist.sim.bow_grip import GRIP_JOINTS
from violinist.sim.mjcf import named_id

SUBSTEPS = 20
"""Physics steps per control step."""
CONTROL_DT = SUBSTEPS * PHYSICS_TIMESTEP
"""Seconds per control step: one 30 fps skeleton frame (= HOP / SAMPLE_RATE)."""

MOUNT_BODY = "mount"
CUT_BODY = "thorax"
"""The body cut out of the violinist: it carries the violin and both arms."""
DROPPED_BODIES: tuple[str, ...] = ("neck", "l_upper_arm")
"""Children of the thorax the arm model leaves out (head and left arm)."""
ARM_BODY = "r_upper_arm"
SHOULDER, ELBOW, WRIST = "right_shoulder", "right_elbow", "right_wrist"
DISTAL_JOINTS: tuple[str, ...] = ("r_forearm_pro", "r_wrist_flex", "r_wrist_dev")
"""Joints that do not move the elbow or wrist points: the posture term gives them a job."""

RANGE_MARGIN = np.deg2rad(3.0)
"""Actuator targets stay this far (rad) inside each joint's range, so that servo overshoot
never carries a joint more than 1 degree past its soft limit."""
PLAN_IK_STEPS = 2
"""DLS iterations per frame for the ``residual`` mode's IK plan (warm-started frame to frame)."""

class ArmEnvError(ViolinistError):
    """Bad environment input: targets of the wrong shape, unknown mode, bad configuration."""


# --------------------------------------------------------------------------------------------
# Model


@contextmanager
def _quiet_empty_prefix_warning() -> Iterator[None]:
    """Silence MuJoCo's "empty prefix" attach warning (it would also write MUJOCO_LOG.TXT into
    the working folder); every other warning goes to the handler that was set before."""
    previous = mujoco.get_mju_user_warning()

    def handler(message: str) -> None:
        if "empty prefix" in message:
            return
        if previous is not None:
            previous(message)
        else:
            _warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        with _warnings.catch_warnings():
            _warnings.filterwarnings("ignore", message=".*empty prefix.*")
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


def build_arm_model(*, scale: BodyScale | None = None,
                    gravity_compensation: bool = True) -> mujoco.MjModel:
    """Compile the arm-only model: thorax, violin and right arm (with the bow) on a mocap mount.

    The mount body's origin is the right shoulder's joint centre and its axes are the thorax's.
    ``scale`` rescales the body first (as :func:`violinist.sim.body.load_model` does).
    ``gravity_compensation`` keeps the body's ``gravcomp`` (gravity fed forward inside every
    substep); False lets gravity act on the arm, which the servos must then hold up.
    """
    from violinist.sim.body import _apply_scale  # the body module owns the rescaling rules

    path = violinist.assets.path("violinist", MODEL_FILE)
    try:
        body = mujoco.MjSpec.from_file(str(path))
        if scale is not None:
            _apply_scale(body, BodyScale.of(body.compile()), scale)
        cut = body.body(CUT_BODY)
        shoulder = np.asarray(body.body(ARM_BODY).pos, dtype=np.float64)
        for b in (cut, body.body(ARM_BODY)):
            if not np.allclose(b.quat, [1, 0, 0, 0]):
                raise ArmEnvError(f"{b.name} must be unrotated in its parent's frame")
        # The cut body keeps its offset in its parent; the frame takes it back so that the
        # shoulder lands on the mount's origin.
        offset = -(np.asarray(cut.pos, dtype=np.float64) + shoulder)
        arm = mujoco.MjSpec()
        arm.modelname = "bowing_arm"
        arm.compiler.autolimits = True
        arm.option.timestep = PHYSICS_TIMESTEP
        arm.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        arm.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        mount = arm.worldbody.add_body(name=MOUNT_BODY, mocap=True)
        frame = mount.add_frame(pos=offset)
        with _quiet_empty_prefix_warning():  # names are kept on purpose
            frame.attach_body(body.body(CUT_BODY), "", "")
            for name in DROPPED_BODIES:
                arm.delete(arm.body(name))
            for name in GRIP_JOINTS:  # the bow stays fixed in the hand, as the grip is drawn
                holder = arm.joint(name).parent  # with its token mass: the hand's carries it
                holder.mass, holder.inertia = 0.0, np.zeros(3)
                arm.delete(arm.actuator(name))
                arm.delete(arm.joint(name))
            for b in arm.bodies:
                if not gravity_compensation:
                    b.gravcomp = 0.0
            model = arm.compile()
    except ValueError as exc:
        raise ArmEnvError(f"cannot build the arm model: {str(exc).splitlines()[0]}") from None
    return model


class ArmSim:
    """An arm model and its data: joint indices, soft ranges and the few steps a rollout needs.

    Joint order is :data:`violinist.sim.body.RIGHT_ARM_JOINTS` throughout (qpos, ctrl, actions).
    """

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = model if model is not None else build_arm_model()
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [named_id(m, mujoco.mjtObj.mjOBJ_JOINT, j, ArmEnvError) for j in RIGHT_ARM_JOINTS]
        aid = [named_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, j, ArmEnvError)
               for j in RIGHT_ARM_JOINTS]
        if aid != list(range(len(aid))) or list(m.jnt_qposadr[jid]) != list(range(len(jid))):
            raise ArmEnvError("the arm model's joints/actuators are not in RIGHT_ARM_JOINTS order")
        self.range = m.jnt_range[jid].copy()
        """(7, 2) rad: each joint's soft limits."""
        self.ctrl_low = self.range[:, 0] + RANGE_MARGIN
        self.ctrl_high = self.range[:, 1] - RANGE_MARGIN
        self.mount_id = named_id(m, mujoco.mjtObj.mjOBJ_BODY, MOUNT_BODY, ArmEnvError)
        self.mocap_id = int(m.body_mocapid[self.mount_id])
        self.site_ids = np.array([named_id(m, mujoco.mjtObj.mjOBJ_SITE, s, ArmEnvError)
                                  for s in (SHOULDER, ELBOW, WRIST)])
        self.distal = np.array([RIGHT_ARM_JOINTS.index(j) for j in DISTAL_JOINTS])

    # -- state ------------------------------------------------------------------------------
    def set_state(self, qpos: np.ndarray, ctrl: np.ndarray | None = None) -> None:
        """Place the arm at ``qpos`` (7,) at rest, servos holding ``ctrl`` (default qpos)."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.ctrl[:] = np.clip(qpos if ctrl is None else ctrl, self.ctrl_low, self.ctrl_high)
        mujoco.mj_kinematics(self.model, d)

    def set_mount(self, mount: np.ndarray) -> None:
        """Move the mount to ``mount`` (7,) = world position (3,) m + orientation quaternion (4,)."""
        self.data.mocap_pos[self.mocap_id] = mount[:3]
        self.data.mocap_quat[self.mocap_id] = mount[3:]

    def step(self, ctrl: np.ndarray) -> None:
        """One control step: servo targets ``ctrl`` (7,) rad, 20 substeps, then kinematics so
        that site positions describe the new state."""
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=SUBSTEPS)
        mujoco.mj_kinematics(self.model, self.data)

    def local_points(self) -> np.ndarray:
        """(2, 3) m: elbow and wrist relative to the shoulder site, in the mount frame."""
        d = self.data
        rel = d.site_xpos[self.site_ids[1:]] - d.site_xpos[self.site_ids[0]]
        return rel @ d.xmat[self.mount_id].reshape(3, 3)

    def world_points(self) -> np.ndarray:
        """(3, 3) m: shoulder, elbow and wrist in world coordinates."""
        return self.data.site_xpos[self.site_ids].copy()

    def absolute_ctrl(self, action: np.ndarray) -> np.ndarray:
        """Map an action in [-1, 1]^7 onto the joints' ranges (inside the margin)."""
        a = np.clip(action, -1.0, 1.0)
        return self.ctrl_low + (a + 1.0) * 0.5 * (self.ctrl_high - self.ctrl_low)

    def absolute_action(self, ctrl: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`absolute_ctrl` (clipped into [-1, 1])."""
        a = 2.0 * (ctrl - self.ctrl_low) / (self.ctrl_high - self.ctrl_low) - 1.0
        return np.clip(a, -1.0, 1.0)


# --------------------------------------------------------------------------------------------
# Poses


def mount_from_skeleton(joints: SkeletonSequence | np.ndarray) -> np.ndarray:
    """Mount poses (T, 7): right-shoulder position (m) + thorax orientation quaternion (w first).

    The thorax frame is read off the skeleton: x from the right to the left shoulder, z from
    the spine toward the thorax (made orthogonal to x), y = z x x. For skeletons read from the
    body this is exactly the body's thorax frame.
    """
    j = as_joints(joints).astype(np.float64)
    x = j[:, JOINT_INDEX["left_shoulder"]] - j[:, JOINT_INDEX["right_shoulder"]]
    up = j[:, JOINT_INDEX["thorax"]] - j[:, JOINT_INDEX["spine"]]
    x_norm = np.linalg.norm(x, axis=1, keepdims=True)
    if np.any(x_norm < 1e-6):
        raise SkeletonError("skeleton has coincident shoulders: no thorax frame")
    x /= x_norm
    z = up - np.sum(up * x, axis=1, keepdims=True) * x
    z_norm = np.linalg.norm(z, axis=1, keepdims=True)
    if np.any(z_norm < 1e-6):
        raise SkeletonError("skeleton's spine is parallel to its shoulders: no thorax frame")
    z /= z_norm
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=2)  # columns are the frame's axes
    out = np.empty((len(j), 7))
    out[:, :3] = j[:, JOINT_INDEX["right_shoulder"]]
    for t in range(len(j)):
        mujoco.mju_mat2Quat(out[t, 3:], rot[t].reshape(-1))
    return out


def mount_rotations(mount: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of mount quaternions ``mount[:, 3:]``."""
    mount = np.asarray(mount, dtype=np.float64)
    rot = np.empty((len(mount), 9))
    for t, q in enumerate(mount[:, 3:]):
        mujoco.mju_quat2Mat(rot[t], q / np.linalg.norm(q))
    return rot.reshape(-1, 3, 3)


def home_arm_qpos(violinist: Violinist | None = None) -> np.ndarray:
    """(7,) rad: the right arm's joints in the body's home keyframe."""
    body = violinist or Violinist()
    return body.home_qpos()[body.qpos_addresses(RIGHT_ARM_JOINTS)]


def initial_arm_qpos(model: mujoco.MjModel, targets: np.ndarray, warm: np.ndarray) -> np.ndarray:
    """(7,) rad: the arm pose (within limits) that best reaches one frame's targets (2, 3),
    by damped least squares from ``warm`` (7,), with the mount at the origin."""
    from violinist.sim.ik import solve_ik

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    origin = data.site_xpos[named_id(model, mujoco.mjtObj.mjOBJ_SITE, SHOULDER, ArmEnvError)]
    result = solve_ik(model, warm, {ELBOW: origin + targets[0], WRIST: origin + targets[1]},
                      RIGHT_ARM_JOINTS, max_steps=200, tol=1e-5)
    return result.qpos.copy()


def ik_plan(arm: ArmSim, targets: np.ndarray, warm: np.ndarray, *,
            steps_per_frame: int = PLAN_IK_STEPS) -> np.ndarray:
    """(T, 7) rad: joint targets (inside the actuators' range) that reach the elbow and wrist
    targets (T, 2, 3) by damped least squares, frame after frame from ``warm`` (7,)."""
    from violinist.sim.ik import track_sites

    data = mujoco.MjData(arm.model)
    mujoco.mj_kinematics(arm.model, data)
    origin = data.site_xpos[arm.site_ids[0]]
    qpos = track_sites(arm.model, {ELBOW: origin + targets[:, 0], WRIST: origin + targets[:, 1]},
                       RIGHT_ARM_JOINTS, warm, steps_per_frame=steps_per_frame, tol=1e-5)
    return np.clip(qpos, arm.ctrl_low, arm.ctrl_high)
