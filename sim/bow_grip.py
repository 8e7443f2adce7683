"""The bow hand's finger stroke: the four fingers, and the bow they hold, flex at the knuckles
as the bow nears the frog and straighten toward the tip, and the thumb bends to keep its tip
under the stick.

- :func:`finger_flex_target`: the fingers' joint angle (rad) a hair contact point asks for.
- :class:`BowGrip`: the grip joints of a model's bow hand (the fingers' ``r_fingers_mcp``, the
  thumb's :data:`THUMB_JOINTS`) and the thumb's angles for each finger angle (a table solved
  once per model on its own geometry, so rescaled bodies get their own).

The bow placement (:mod:`violinist.sim.bow_placement`) sets the fingers' angle from
:func:`finger_flex_target`, the thumb from it, and then places the bow with the hand's other
joints. Models without these joints (the arm environment's, whose bow is fixed to the hand)
have no grip.
"""

from __future__ import annotations

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import ViolinistError
from violinist.sim.body import BOW_BODY

FINGERS_JOINT = "r_fingers_mcp"
"""The bow hand's four fingers, flexing together at the knuckles and turning the bow."""
THUMB_JOINTS: tuple[str, ...] = ("r_thumb_cmc", "r_thumb_cmc_abd", "r_thumb_mcp")
"""The bow hand's thumb (CMC in and out of its plane, MCP): they follow the fingers
(:meth:`BowGrip.thumb_for`)."""
GRIP_JOINTS: tuple[str, ...] = THUMB_JOINTS + (FINGERS_JOINT,)
THUMB_TIP_SITE = "right_thumb_tip"
"""The thumb's tip, kept where it rests under the stick in the bow's frame."""
FLEX_AT_FROG_RAD = float(np.radians(8.0))
FLEX_AT_TIP_RAD = float(np.radians(-12.0))
"""The fingers' angle (rad, 0 the grip as drawn, flexion positive) asked for with the hair on the
string at its frog end and at its tip end, linear in between: flexed at the frog, straighter
at the tip, as violin pedagogy describes the fingers' part of the stroke (Galamian,
"Principles of Violin Playing and Teaching", 1962). The amount is chosen, not measured: it
stays 2 degrees inside the joint's range (which the thumb's reach bounds at 10 degrees of
flexion)."""
TABLE_POINTS = 29
"""Finger angles over the joint's range at which the thumb's angles are solved."""
THUMB_ITERATIONS = 50
"""Damped least-squares iterations at most per table point (each from its neighbour's)."""
THUMB_DAMPING = 1e-6
THUMB_TOLERANCE_M = 2e-4
"""The thumb's tip stays this close (m) to its place in the bow's frame over the whole table."""


class BowGripError(ViolinistError):
    """The model's bow hand cannot keep its thumb under the stick."""


def finger_flex_target(hair_fraction: float | np.ndarray) -> float | np.ndarray:
    """The fingers' angle (rad) for a hair contact at ``hair_fraction`` (0 the frog end of the
    hair .. 1 its tip end), clipped to 0..1."""
    u = np.clip(hair_fraction, 0.0, 1.0)
    return FLEX_AT_FROG_RAD + (FLEX_AT_TIP_RAD - FLEX_AT_FROG_RAD) * u


class BowGrip:
    """The grip joints of ``model``: ``fingers`` (qpos address) and ``thumb`` (3,) addresses,
    the fingers' range ``lo``..``hi`` (rad), and the thumb's angles (rad) for each finger angle:
    those that keep the thumb's tip where it rests in the bow's frame in the grip as drawn
    (all grip joints 0), solved by damped least squares on the model's own geometry."""

    def __init__(self, model: mujoco.MjModel) -> None:
        thumb = [model.joint(name) for name in THUMB_JOINTS]
        fingers = model.joint(FINGERS_JOINT)
        self.fingers = int(fingers.qposadr[0])
        self.thumb = np.array([int(j.qposadr[0]) for j in thumb])
        thumb_dofs = np.array([int(j.dofadr[0]) for j in thumb])
        self.lo, self.hi = (float(x) for x in model.jnt_range[fingers.id])
        thumb_lo = model.jnt_range[[j.id for j in thumb], 0]
        thumb_hi = model.jnt_range[[j.id for j in thumb], 1]
        data = mujoco.MjData(model)
        if model.nkey:
            data.qpos[:] = model.key_qpos[0]
        data.qpos[self.thumb] = 0.0
        data.qpos[self.fingers] = 0.0
        site = model.site(THUMB_TIP_SITE).id
        bow = model.body(BOW_BODY).id
        mujoco.mj_kinematics(model, data)
        rest = (data.site_xpos[site] - data.xpos[bow]) @ data.xmat[bow].reshape(3, 3)
        jacp = np.zeros((3, model.nv))
        self.table_fingers = np.linspace(self.lo, self.hi, TABLE_POINTS)
        angles = np.zeros((TABLE_POINTS, len(thumb)))
        zero = int(np.argmin(np.abs(self.table_fingers)))
        # Out from the grip as drawn in both directions, each solve from its neighbour's.
        for order in (range(zero, TABLE_POINTS), range(zero, -1, -1)):
            q = np.zeros(len(thumb))
            for k in order:
                data.qpos[self.fingers] = self.table_fingers[k]
                for _ in range(THUMB_ITERATIONS):
                    data.qpos[self.thumb] = q
                    mujoco.mj_kinematics(model, data)
                    target = data.xpos[bow] + data.xmat[bow].reshape(3, 3) @ rest
                    error = target - data.site_xpos[site]
                    if float(error @ error) < (0.1 * THUMB_TOLERANCE_M) ** 2:
                        break
                    mujoco.mj_comPos(model, data)
                    mujoco.mj_jacSite(model, data, jacp, None, site)
                    j = jacp[:, thumb_dofs]
                    q = np.clip(q + j.T @ np.linalg.solve(j @ j.T + THUMB_DAMPING * np.eye(3),
                                                          error), thumb_lo, thumb_hi)
                if np.linalg.norm(error) > THUMB_TOLERANCE_M:
                    raise BowGripError(
                        f"the thumb cannot keep its tip under the stick with the fingers at "
                        f"{np.degrees(self.table_fingers[k]):.0f} deg")
                angles[k] = q

        self.table_thumb = angles

    @classmethod
    def of(cls, model: mujoco.MjModel) -> BowGrip | None:
        """The model's grip, or None for a model without the grip joints."""
        for name in GRIP_JOINTS:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) < 0:
                return None
        return cls(model)

    def thumb_for(self, fingers: float | np.ndarray) -> np.ndarray:
        """The thumb's angles (..., 3) rad for the fingers' angle(s) ``fingers`` (rad), linear
        between the table's points (held at its ends)."""
        table = self.table_fingers
        f = np.clip(np.asarray(fingers, dtype=np.float64), table[0], table[-1])
        k = np.clip(np.searchsorted(table, f), 1, len(table) - 1)
        w = ((f - table[k - 1]) / (table[k] - table[k - 1]))[..., None]
        return self.table_thumb[k - 1] + w * (self.table_thumb[k] - self.table_thumb[k - 1])

    def set_fingers(self, qpos: np.ndarray, fingers: float) -> None:
        """Set the fingers' angle ``fingers`` (rad, clipped to the joint's range) and the thumb
        after it in one pose ``qpos`` (nq,), in place."""
        f = min(max(float(fingers), self.lo), self.hi)
        qpos[self.fingers] = f
        qpos[self.thumb] = self.thumb_for(f)

    def hold(self, qpos: np.ndarray) -> np.ndarray:
        """``qpos`` (nq,) or (T, nq) with the thumb set from the fingers, in place; returned."""
        qpos[..., self.thumb] = self.thumb_for(qpos[..., self.fingers])
        return qpos
