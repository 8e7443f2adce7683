"""Inverse kinematics: damped least squares on site Jacobians, within the joint limits.

The step solves ``(J^T W J + damping I) dq = J^T W e`` for the chosen joints (the method of
dm_control's ``utils/inverse_kinematics.py``), then keeps the pose in range with a limit-aware
projection: ``q + dq`` is clamped into each joint's range, and the joints the clamp stopped at a
limit are frozen while the step is solved again for the others (at most one pass per joint),
so the remaining joints make up for the blocked ones instead of stalling.

Every function works on its own MjData: the caller's ``qpos`` and MjData are never modified.
"""

from __future__ import annotations

import math

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _gesv

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import ViolinistError
from violinist.models.skeleton import JOINT_INDEX, JOINT_NAMES, ROOT, SkeletonSequence, as_joints
from violinist.sim.body import ALL_JOINTS, RIGHT_ARM_JOINTS, Violinist
from violinist.sim.mjcf import named_id

MAX_UPDATE_NORM = 0.5
"""Largest joint step per iteration (rad): keeps the linearisation honest on big moves."""
TRACK_STEPS = 8
"""Iterations per frame in :func:`track_sites` (warm-started from the previous frame)."""
FIRST_FRAME_STEPS = 200
"""Iterations for the first frame of a track, which may start far from the targets."""

RETARGET_SITES: tuple[str, ...] = tuple(
    name for name in JOINT_NAMES
    if name not in ("hip", "right_hip", "right_knee", "left_hip", "left_knee")
)
"""Skeleton joints that the body's joints can move (the pelvis and legs are fixed)."""
SEEN_MARGIN_M = 0.01
"""How far past a clearance pair's threshold its distance is measured (m): the slack that
lets :meth:`ClearanceRows.rows` skip a clear pair until its geoms have moved that far
(with :attr:`Clearance.skip_clear`; without it a clear pair is measured only to its
threshold, which is cheaper)."""
RIGHT_ARM_SITES: tuple[str, ...] = ("right_elbow", "right_wrist")
"""Skeleton sites that only the right arm's joints move."""


class IKError(ViolinistError):
    """An IK request that cannot be set up (unknown site or joint, bad target shape)."""


@dataclass(frozen=True)
class Clearance:
    """Geoms the IK keeps apart: ``pairs`` of (moving geom, obstacle geom) names, at least
    ``margin_m`` metres apart, less the pair's entry of ``allowances_m`` where given (metres
    of overlap that pair may have: flesh pressed on wood). A pair nearer than that adds a row
    to the least squares that pushes the moving geom's nearest point away along the pair's
    normal, weighted by ``weight`` against the sites' (m of distance deficit worth a metre
    of site error). ``skip_clear`` measures again only the pairs whose geoms may have come
    near since they were last measured (:meth:`ClearanceRows.rows`; the same rows, found
    sooner where many small geoms move a little, as a hand's phalanges do; where a long geom
    turns, as the bow does, nothing is skipped and the bookkeeping costs)."""

    pairs: tuple[tuple[str, str], ...]
    margin_m: float = 0.01
    weight: float = 1.0
    allowances_m: tuple[float, ...] = ()
    skip_clear: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise IKError(f"clearance margin must be >= 0 m, got {self.margin_m}")
        if not (math.isfinite(self.weight) and self.weight > 0):
            raise IKError(f"clearance weight must be > 0, got {self.weight}")
        if self.allowances_m and len(self.allowances_m) != len(self.pairs):
            raise IKError(f"{len(self.allowances_m)} clearance allowances for "
                          f"{len(self.pairs)} pairs")
        if not all(math.isfinite(a) and a >= 0 for a in self.allowances_m):
            raise IKError("clearance allowances must be finite and >= 0 m")

    def thresholds(self) -> np.ndarray:
        """(P,) metres: each pair's least distance (the margin less its allowance)."""
        allowances = np.asarray(self.allowances_m or np.zeros(len(self.pairs)), dtype=float)
        return self.margin_m - allowances


@dataclass(frozen=True)
class Reach:
    """What a frame of :func:`track_sites` must reach before it stops, given up to
    ``max_steps`` more iterations when its regular ones leave it short: each site of ``sites``
    within ``tol_m`` of its target in the frames its (T,) bool mask marks, and no pair of the
    track's :class:`Clearance` more than ``depth_m`` nearer than its threshold. In those
    iterations the marked sites weigh ``boost`` times their weight. With ``restart`` (and a
    track's ``base``), a frame that they still leave more than ``depth_m`` inside its
    clearance is solved again the same way from ``base``'s pose of that frame, and keeps
    whichever of the two solutions is less deep: a track warm-started from the previous frame
    can stay caught where a sudden move (a shift of the hand over half the string) left a
    phalanx inside the violin, and the next frames start from there."""

    sites: Mapping[str, np.ndarray]
    tol_m: float = 0.002
    depth_m: float = 0.003
    max_steps: int = 16
    boost: float = 1.0
    restart: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tol_m) and self.tol_m > 0):
            raise IKError(f"reach tolerance must be > 0 m, got {self.tol_m}")
        if not (math.isfinite(self.depth_m) and self.depth_m >= 0):
            raise IKError(f"reach depth must be >= 0 m, got {self.depth_m}")
        if self.max_steps < 0:
            raise IKError(f"reach steps must be >= 0, got {self.max_steps}")
        if not (math.isfinite(self.boost) and self.boost > 0):
            raise IKError(f"reach boost must be > 0, got {self.boost}")


@dataclass(frozen=True)
class IKResult:
    """``qpos`` (nq,) the solved pose; ``err_norm`` metres, the norm of the stacked site
    errors; ``steps`` iterations run; ``success`` when ``err_norm`` fell below ``tol``."""

    qpos: np.ndarray
    err_norm: float
    steps: int
    success: bool


class ClearanceRows:
    """A :class:`Clearance` compiled for a model and the dofs ``dadr`` an IK moves."""

    def __init__(self, model: mujoco.MjModel, clearance: Clearance, dadr: np.ndarray) -> None:
        self.model, self.clearance, self.dadr = model, clearance, np.asarray(dadr, dtype=int)
        self.pairs = np.array([[_id(model, mujoco.mjtObj.mjOBJ_GEOM, a),
                                _id(model, mujoco.mjtObj.mjOBJ_GEOM, b)]
                               for a, b in clearance.pairs], dtype=int).reshape(-1, 2)
        self.thresholds = clearance.thresholds()
        self._reach = model.geom_rbound[self.pairs[:, 0]] + model.geom_rbound[self.pairs[:, 1]] \
            + np.maximum(self.thresholds, 0.0)
        self._skip = clearance.skip_clear
        seen_margin = SEEN_MARGIN_M if self._skip else 0.0
        self._calls = [(int(a), int(b), float(t), max(float(t), 1e-4) + seen_margin,
                        int(model.geom_bodyid[a]))
                       for (a, b), t in zip(self.pairs, self.thresholds)]
        self._jac = np.zeros((3, model.nv))
        self._fromto = np.zeros(6)
        self.deepest_m = 0.0
        # For the skip in rows() (Clearance.skip_clear): each geom's travel (m, a bound on how
        # far any point of it has moved, summed over the calls), each pair's last measured
        # distance (a lower bound: mj_geomDistance stops at distmax) and its geoms' travel then.
        self._geoms, slots = np.unique(self.pairs, return_inverse=True)
        self._slots = slots.reshape(-1, 2)
        self._rbound = model.geom_rbound[self._geoms] / math.sqrt(2.0)
        self._travel = np.zeros(len(self._geoms))
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._seen = np.full(len(self.pairs), -np.inf)
        self._seen_travel = np.zeros((len(self.pairs), 2))

    def rows(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Rows (K, n) and residuals (K,) of the pairs nearer than their thresholds
        (weighted), in ``data``'s kinematics (mj_kinematics and mj_comPos run). K is 0 when
        all are clear. Sets ``deepest_m``, the largest shortfall below a threshold (m, 0
        when clear)."""
        n = len(self.dadr)
        self.deepest_m = 0.0
        if len(self.pairs) == 0:
            return np.zeros((0, n)), np.zeros(0)
        model = self.model
        centres = data.geom_xpos
        gap = centres[self.pairs[:, 0]] - centres[self.pairs[:, 1]]
        near = np.einsum("ij,ij->i", gap, gap) < self._reach ** 2
        # A pair measured before is nearer now by at most its two geoms' travel since: no
        # point of a geom moves further than its centre's shift plus its bounding radius
        # times the chord of its turn (||R - R'||_F / sqrt 2). A pair that cannot have come
        # within its threshold is not measured again (exact: measuring it would find it clear).
        travel, slots = self._travel, self._slots
        if self._skip:
            pos, mat = centres[self._geoms], data.geom_xmat[self._geoms]
            if self._last is not None:
                last_pos, last_mat = self._last
                travel += np.sqrt(np.einsum("gi,gi->g", pos - last_pos, pos - last_pos)) \
                    + self._rbound * np.sqrt(np.einsum("gi,gi->g", mat - last_mat,
                                                       mat - last_mat))
            self._last = (pos, mat)
            near &= self._seen - (travel[slots] - self._seen_travel).sum(axis=1) \
                < self.thresholds
        rows, residuals = [], []
        scale = math.sqrt(self.clearance.weight)
        fromto, distance = self._fromto, mujoco.mj_geomDistance
        seen, seen_travel = self._seen, self._seen_travel
        for k in np.flatnonzero(near).tolist():
            a, b, least, distmax, body = self._calls[k]
            dist = distance(model, data, a, b, distmax, fromto)
            seen[k] = dist
            seen_travel[k] = travel[slots[k]]
            if dist >= least:
                continue
            p1, p2 = fromto[:3].copy(), fromto[3:]
            normal = (p2 - p1) / dist if abs(dist) > 1e-9 else centres[b] - centres[a]
            normal = normal / max(float(np.linalg.norm(normal)), 1e-12)  # from a toward b
            mujoco.mj_jac(model, data, self._jac, None, p1, body)
            rows.append(-scale * (normal @ self._jac[:, self.dadr]))
            residuals.append(scale * (least - dist))
            self.deepest_m = max(self.deepest_m, least - dist)
        if not rows:
            return np.zeros((0, n)), np.zeros(0)
        return np.array(rows), np.array(residuals)


class _Problem:
    """Index bookkeeping and scratch arrays shared by the solvers."""

    def __init__(self, model: mujoco.MjModel, sites: Sequence[str], joints: Sequence[str],
                 weights: Mapping[str, float] | None,
                 clearance: Clearance | None = None) -> None:
        if not sites:
            raise IKError("no target sites")
        if not joints:
            raise IKError("no joints to move")
        self.model = model
        self.site_ids = np.array([_id(model, mujoco.mjtObj.mjOBJ_SITE, s)
                                  for s in sites])
        joint_ids = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        for j, jid in zip(joints, joint_ids):
            if int(model.jnt_type[jid]) not in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                                int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise IKError(f"joint {j!r} is not a hinge or slide joint")
        self.qadr = model.jnt_qposadr[joint_ids].astype(int)
        self.dadr = model.jnt_dofadr[joint_ids].astype(int)
        limited = model.jnt_limited[joint_ids].astype(bool)
        rng = model.jnt_range[joint_ids]
        self.lower = np.where(limited, rng[:, 0], -np.inf)
        self.upper = np.where(limited, rng[:, 1], np.inf)
        weights = dict(weights or {})
        unknown = set(weights) - set(sites)
        if unknown:
            raise IKError(f"weights for sites that have no target: {sorted(unknown)}")
        w = np.array([float(weights.get(s, 1.0)) for s in sites])
        if np.any(w <= 0) or not np.all(np.isfinite(w)):
            raise IKError("site weights must be finite and > 0")
        self.row_weight = np.repeat(np.sqrt(w), 3)
        self.jacs = np.zeros((len(sites), 3, model.nv))  # each site's (3, nv), contiguous
        self.clearance = (ClearanceRows(model, clearance, self.dadr)
                          if clearance is not None else None)

    def clearance_rows(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        if self.clearance is None:
            return np.zeros((0, len(self.dadr))), np.zeros(0)
        return self.clearance.rows(data)

    def error(self, data: mujoco.MjData, targets: np.ndarray) -> np.ndarray:
        """(3S,) target minus site position, after kinematics on ``data``."""
        return (targets - data.site_xpos[self.site_ids]).reshape(-1)

    def jacobian(self, data: mujoco.MjData) -> np.ndarray:
        """(3S, n) the sites' Jacobian over the moved joints."""
        jacs, model = self.jacs, self.model
        for k, sid in enumerate(self.site_ids.tolist()):
            mujoco.mj_jacSite(model, data, jacs[k], None, sid)
        return jacs[:, :, self.dadr].reshape(-1, len(self.dadr))

    def deeper_than(self, depth_m: float) -> bool:
        """True when the last measured pose left a clearance pair more than ``depth_m`` below
        its threshold."""
        return self.clearance is not None and self.clearance.deepest_m > depth_m

    def short_of(self, data: mujoco.MjData, targets: np.ndarray, must: np.ndarray,
                 reach: Reach) -> bool:
        """True when ``data``'s pose (kinematics run) leaves a site that ``must`` (S,) bool
        reach farther than ``reach.tol_m`` from its target (S, 3), or a clearance pair more
        than ``reach.depth_m`` below its threshold."""
        if self.deeper_than(reach.depth_m):
            return True
        if not must.any():
            return False
        gap = targets[must] - data.site_xpos[self.site_ids[must]]
        return bool(np.einsum("ij,ij->i", gap, gap).max() > reach.tol_m ** 2)

    def step(self, data: mujoco.MjData, targets: np.ndarray, damping: float,
             max_iter: int, tol: float) -> tuple[float, int]:
        """Iterate in place on ``data.qpos``; returns (err_norm, steps)."""
        model = self.model
        q = data.qpos
        _kinematics(model, data)
        err = self.error(data, targets)
        err_norm = math.sqrt(float(err @ err))
        rows, deficit = self.clearance_rows(data)
        steps = 0
        n = len(self.qadr)
        lower, upper, weight = self.lower, self.upper, self.row_weight
        while (err_norm >= tol or len(deficit)) and steps < max_iter:
            steps += 1
            J = self.jacobian(data) * weight[:, None]
            e = err * weight
            if len(deficit):
                J, e = np.vstack([J, rows]), np.concatenate([e, deficit])
            q_old = q[self.qadr]
            delta = _solve_dls(J, e, damping)  # the step, frozen joints included
            proposed = q_old + delta
            clamped = np.minimum(np.maximum(proposed, lower), upper)
            blocked = clamped != proposed
            free = ~blocked
            while blocked.any() and free.any():
                # Freeze the joints that hit a limit there and re-solve for the others.
                delta[blocked] = clamped[blocked] - q_old[blocked]
                residual = e - J[:, ~free] @ delta[~free]
                delta[free] = _solve_dls(J[:, free], residual, damping)
                proposed = q_old + delta
                clamped = np.minimum(np.maximum(proposed, lower), upper)
                blocked = free & (clamped != proposed)
                free &= ~blocked
            q_new = np.minimum(np.maximum(q_old + delta, lower), upper)
            q[self.qadr] = q_new
            _kinematics(model, data)
            err = self.error(data, targets)
            err_norm = math.sqrt(float(err @ err))
            rows, deficit = self.clearance_rows(data)
            if float(np.abs(q_new - q_old).max()) < 1e-12:
                break  # every joint that could help is at a limit: no further progress
        return err_norm, steps


def solve_ik(model: mujoco.MjModel, qpos0: np.ndarray, targets: Mapping[str, np.ndarray],
             joints: Sequence[str], *, tol: float = 1e-4, max_steps: int = 100,
             damping: float = 1e-3, weights: Mapping[str, float] | None = None,
             clearance: Clearance | None = None) -> IKResult:
    """Move ``joints`` from pose ``qpos0`` (nq,) so that each named site reaches its world
    target (3,) metres; other joints keep their ``qpos0`` values.

    ``weights`` (per site, default 1) weigh the sites' errors; ``err_norm`` is unweighted.
    ``clearance`` keeps its geom pairs apart (see :class:`Clearance`).
    """
    sites = list(targets)
    problem = _Problem(model, sites, joints, weights, clearance)
    goal = _targets_array(targets, sites)
    data = mujoco.MjData(model)
    data.qpos[:] = _check_qpos(model, qpos0)
    err_norm, steps = problem.step(data, goal, damping, max_steps, tol)
    return IKResult(qpos=data.qpos.copy(), err_norm=err_norm, steps=steps,
                    success=bool(err_norm < tol))


def track_sites(model: mujoco.MjModel, targets: Mapping[str, np.ndarray],
                joints: Sequence[str], qpos0: np.ndarray, *, tol: float = 1e-4,
                steps_per_frame: int = TRACK_STEPS, first_frame_steps: int = FIRST_FRAME_STEPS,
                damping: float = 1e-3,
                weights: Mapping[str, float] | None = None,
                clearance: Clearance | None = None,
                base: np.ndarray | None = None,
                frame_weights: Mapping[str, np.ndarray] | None = None,
                reach: Reach | None = None) -> np.ndarray:
    """Follow site trajectories ``targets[site]`` (T, 3) metres frame by frame.

    Each frame starts from the previous frame's solution (the first from ``qpos0``) and runs
    at most ``steps_per_frame`` iterations; ``clearance`` keeps its geom pairs apart (see
    :class:`Clearance`). ``base`` (T, nq), when given, sets every joint that is not moved at
    each frame (e.g. the fingers' IK on an arm's track). ``frame_weights`` (per site, (T,)
    values > 0, 1 where a site is not named) multiply ``weights`` frame by frame: a site that
    matters in some frames only. ``reach`` gives a frame left short of it more iterations
    (see :class:`Reach`). Returns poses (T, nq).
    """
    sites = list(targets)
    problem = _Problem(model, sites, joints, weights, clearance)
    paths = [np.asarray(targets[s], dtype=np.float64) for s in sites]
    T = len(paths[0])
    for s, p in zip(sites, paths):
        if p.ndim != 2 or p.shape != (T, 3):
            raise IKError(f"target path for {s!r} must have shape ({T}, 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise IKError(f"target path for {s!r} contains NaN or inf")
    if T == 0:
        raise IKError("target paths have no frames")
    goal = np.stack(paths, axis=1)  # (T, S, 3)
    if base is not None:
        base = np.asarray(base, dtype=np.float64)
        if base.shape != (T, model.nq):
            raise IKError(f"base poses must have shape ({T}, {model.nq}), got {base.shape}")
        fixed = np.setdiff1d(np.arange(model.nq), problem.qadr)
    row_weights = None
    if frame_weights is not None:
        unknown = set(frame_weights) - set(sites)
        if unknown:
            raise IKError(f"frame weights for sites that have no target: {sorted(unknown)}")
        factor = np.ones((T, len(sites)))
        for k, s in enumerate(sites):
            if s in frame_weights:
                weight = np.asarray(frame_weights[s], dtype=np.float64)
                if weight.shape != (T,):
                    raise IKError(f"frame weights for {s!r} must have shape ({T},)")
                factor[:, k] = weight
        if not np.all(np.isfinite(factor)) or np.any(factor <= 0):
            raise IKError("frame weights must be finite and > 0")
        row_weights = problem.row_weight[None, :] * np.repeat(np.sqrt(factor), 3, axis=1)
    must_reach = _reach_masks(reach, sites, T)
    data = mujoco.MjData(model)
    data.qpos[:] = _check_qpos(model, qpos0)
    out = np.empty((T, model.nq))
    for t in range(T):
        if base is not None:
            data.qpos[fixed] = base[t, fixed]
        if row_weights is not None:
            problem.row_weight = row_weights[t]
        steps = first_frame_steps if t == 0 else steps_per_frame
        problem.step(data, goal[t], damping, steps, tol)
        if reach is not None:
            _reach_frame(problem, data, goal[t], must_reach[t], reach, damping)
            if reach.restart and base is not None and problem.deeper_than(reach.depth_m):
                caught, caught_depth = data.qpos.copy(), problem.clearance.deepest_m
                data.qpos[:] = base[t]
                problem.step(data, goal[t], damping, steps, tol)
                _reach_frame(problem, data, goal[t], must_reach[t], reach, damping)
                if problem.clearance.deepest_m >= caught_depth:
                    data.qpos[:] = caught
        out[t] = data.qpos
    return out


def _reach_frame(problem: _Problem, data: mujoco.MjData, goal: np.ndarray, must: np.ndarray,
                 reach: Reach, damping: float) -> None:
    """Up to ``reach.max_steps`` more iterations, one at a time, the sites ``must`` (S,) bool
    weighted ``reach.boost`` times, while the pose is short of ``reach``."""
    if not problem.short_of(data, goal, must, reach):
        return
    weight = problem.row_weight
    problem.row_weight = weight * np.repeat(np.where(must, math.sqrt(reach.boost), 1.0), 3)
    for _ in range(reach.max_steps):
        problem.step(data, goal, damping, 1, 0.0)
        if not problem.short_of(data, goal, must, reach):
            break
    problem.row_weight = weight


def retarget_skeleton(violinist: Violinist, joints: SkeletonSequence | np.ndarray, *,
                      qpos0: np.ndarray | None = None,
                      joint_names: Sequence[str] = ALL_JOINTS,
                      sites: Sequence[str] = RETARGET_SITES,
                      steps_per_frame: int = 20, right_arm: bool = True) -> np.ndarray:
    """Fit the whole body (torso, neck, both arms) to a skeleton (T, 15, 3) metres (a
    SkeletonSequence, or an array that is validated first).

    The skeleton is translated frame by frame so that its hip lies on the body's hip, then
    the body's skeleton ``sites`` track it (:func:`track_sites`, from ``qpos0``, by default the
    home pose) by moving ``joint_names``. ``right_arm=False`` leaves the right arm's joints
    and sites out (for a right arm that a policy will drive). Returns poses (T, nq).
    """
    if not right_arm:
        joint_names = tuple(j for j in joint_names if j not in RIGHT_ARM_JOINTS)
        sites = tuple(s for s in sites if s not in RIGHT_ARM_SITES)
    joints = as_joints(joints).astype(np.float64)
    model = violinist.model
    start = violinist.home_qpos() if qpos0 is None else _check_qpos(model, qpos0)
    body_hip = violinist.site_positions(start, ["hip"])[0]
    aligned = joints - joints[:, ROOT:ROOT + 1, :] + body_hip
    targets = {name: aligned[:, JOINT_INDEX[name]] for name in sites}
    return track_sites(model, targets, joint_names, start, steps_per_frame=steps_per_frame)


# --- helpers ------------------------------------------------------------------------------
def _solve_dls(J: np.ndarray, e: np.ndarray, damping: float) -> np.ndarray:
    """(n,) the damped least-squares step ``(J^T J + damping I)^-1 J^T e`` for ``J`` (m, n),
    ``e`` (m,), its norm capped at :data:`MAX_UPDATE_NORM` (LAPACK's ``gesv`` called
    directly: NumPy's wrapper costs more than the solve at these sizes)."""
    hess = J.T @ J
    hess.flat[::hess.shape[0] + 1] += damping
    dq = _gesv(hess, J.T @ e, overwrite_a=1, overwrite_b=1)[2]
    norm = math.sqrt(float(dq @ dq))
    if norm > MAX_UPDATE_NORM:
        dq *= MAX_UPDATE_NORM / norm
    return dq


def _kinematics(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    return named_id(model, kind, name, IKError)


def _targets_array(targets: Mapping[str, np.ndarray], sites: list[str]) -> np.ndarray:
    goal = np.array([np.asarray(targets[s], dtype=np.float64).reshape(-1) for s in sites])
    if goal.shape != (len(sites), 3):
        raise IKError(f"each target must be a 3-vector, got shape {goal.shape[1:]}")
    if not np.all(np.isfinite(goal)):
        raise IKError("targets contain NaN or inf")
    return goal


def _reach_masks(reach: Reach | None, sites: list[str], T: int) -> np.ndarray:
    """(T, S) bool: the frames in which each site must come within ``reach.tol_m``."""
    masks = np.zeros((T, len(sites)), dtype=bool)
    if reach is None:
        return masks
    unknown = set(reach.sites) - set(sites)
    if unknown:
        raise IKError(f"reach masks for sites that have no target: {sorted(unknown)}")
    for k, s in enumerate(sites):
        if s in reach.sites:
            mask = np.asarray(reach.sites[s])
            if mask.shape != (T,):
                raise IKError(f"reach mask for {s!r} must have shape ({T},)")
            masks[:, k] = mask.astype(bool)
    return masks


def _check_qpos(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.shape != (model.nq,):
        raise IKError(f"qpos must have shape ({model.nq},), got {qpos.shape}")
    return qpos.copy()
