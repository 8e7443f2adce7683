"""Posture tables: an arm's IK poses over a grid of two task coordinates, solved once per body,
so that the same bow or finger placement always gives the same arm posture."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.sim.ik import Clearance, track_sites

IK_TOLERANCE = 5e-5
"""Stacked site error (m) at which a frame's IK stops early."""
FIRST_FRAME_STEPS = 300
"""IK iterations on the first frame of a track (the first lead-in frame or table sweep)."""
# --- posture tables -------------------------------------------------------------------------
RIGHT_TABLE_STRINGS = np.linspace(0.0, 3.0, 7)
"""String coordinates of the right arm's posture table (the bowing-frame knots)."""
RIGHT_TABLE_POSITIONS = np.linspace(0.0, 1.0, 11)
"""Bow positions of the right arm's posture table (0 frog .. 1 tip)."""
LEFT_TABLE_STRINGS = np.linspace(0.0, 3.0, 7)
"""String coordinates of the left arm's posture table (half strings)."""
LEFT_TABLE_POSITIONS = np.linspace(0.0, 0.8, 9)
"""Stopping places of the left arm's posture table (fraction of the string from the nut; 0.8
is the E string's G7, the top of the violin's range)."""
TABLE_SUBSTEPS = 3
"""IK frames per grid cell on a table sweep."""
TABLE_STEPS_PER_FRAME = 12
"""IK iterations per frame of a table sweep."""



class PostureTable:
    """An arm's poses over a grid of two task coordinates ``(a, b)`` (e.g. string coordinate
    and bow position), solved by IK along fixed sweeps from a start pose: from ``start_ab`` to
    the nearest grid point, along ``a`` in both directions, then along ``b`` from each of those
    poses in both directions. :meth:`postures` interpolates (bilinearly) the world positions of
    the posture sites in those poses: weak IK targets that give a placement the same posture
    wherever in a performance it occurs. ``task_weights``, when given, returns for coordinates
    (T,) each named target's weight factor (T,) (> 0; 1 for a target it does not name): a
    target that matters in part of the grid only.
    """

    def __init__(self, model: mujoco.MjModel, start: np.ndarray, joints: Sequence[str],
                 task: Callable[[np.ndarray, np.ndarray], dict[str, np.ndarray]],
                 weights: dict[str, float] | None, sites: Sequence[str],
                 grid_a: np.ndarray, grid_b: np.ndarray, start_ab: tuple[float, float],
                 clearance: Clearance | None = None,
                 task_weights: Callable[[np.ndarray, np.ndarray],
                                        dict[str, np.ndarray]] | None = None) -> None:
        self.grid_a = np.asarray(grid_a, dtype=np.float64)
        self.grid_b = np.asarray(grid_b, dtype=np.float64)
        self.sites = tuple(sites)
        self._model, self._joints, self._task, self._weights = model, joints, task, weights
        self._task_weights = task_weights
        self._clearance = clearance
        ja = int(np.argmin(np.abs(self.grid_a - start_ab[0])))
        jb = int(np.argmin(np.abs(self.grid_b - start_ab[1])))
        poses = np.empty((len(self.grid_a), len(self.grid_b), model.nq))
        poses[ja, jb] = self._sweep(start, [start_ab[0], self.grid_a[ja]],
                                    [start_ab[1], self.grid_b[jb]],
                                    first_steps=FIRST_FRAME_STEPS)[-1]
        for rows in (range(ja, -1, -1), range(ja, len(self.grid_a))):
            rows = list(rows)
            path = self._sweep(poses[ja, jb], self.grid_a[rows],
                               np.full(len(rows), self.grid_b[jb]))
            poses[rows, jb] = path[::TABLE_SUBSTEPS]
        for i in range(len(self.grid_a)):
            for cols in (range(jb, -1, -1), range(jb, len(self.grid_b))):
                cols = list(cols)
                path = self._sweep(poses[i, jb], np.full(len(cols), self.grid_a[i]),
                                   self.grid_b[cols])
                poses[i, cols] = path[::TABLE_SUBSTEPS]
        self.poses = poses
        """(len(grid_a), len(grid_b), nq) the solved poses."""
        data = mujoco.MjData(model)
        ids = [model.site(name).id for name in self.sites]
        self.positions = np.empty((len(self.grid_a), len(self.grid_b), len(ids), 3))
        for i in range(len(self.grid_a)):
            for j in range(len(self.grid_b)):
                data.qpos[:] = poses[i, j]
                mujoco.mj_kinematics(model, data)
                self.positions[i, j] = data.site_xpos[ids]

    def _sweep(self, start: np.ndarray, a_knots: Sequence[float], b_knots: Sequence[float],
               first_steps: int = TABLE_STEPS_PER_FRAME) -> np.ndarray:
        """Track the task from ``start`` through the knots, :data:`TABLE_SUBSTEPS` frames per
        knot interval; returns the poses, one per frame, the knots at multiples of SUBSTEPS."""
        a_knots, b_knots = np.asarray(a_knots, float), np.asarray(b_knots, float)
        if len(a_knots) == 1:
            a, b = a_knots, b_knots
        else:
            t = np.arange((len(a_knots) - 1) * TABLE_SUBSTEPS + 1) / TABLE_SUBSTEPS
            k = np.arange(len(a_knots))
            a, b = np.interp(t, k, a_knots), np.interp(t, k, b_knots)
        return track_sites(self._model, self._task(a, b), self._joints, start,
                           tol=IK_TOLERANCE, steps_per_frame=TABLE_STEPS_PER_FRAME,
                           first_frame_steps=first_steps, weights=self._weights,
                           clearance=self._clearance,
                           frame_weights=None if self._task_weights is None
                           else self._task_weights(a, b))

    def postures(self, a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        """Posture-site positions (T, 3) for coordinates (T,), bilinear in the grid (clamped)."""
        value = self._bilinear(self.positions, a, b)
        return {site: value[:, k] for k, site in enumerate(self.sites)}

    def pose_values(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(T, nq) the solved poses' joint values for coordinates (T,), bilinear in the grid
        (clamped): a placement's pose read from the table instead of solved again."""
        return self._bilinear(self.poses, a, b)

    def _bilinear(self, values: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``values`` (len(grid_a), len(grid_b), ...) at coordinates (T,): (T, ...)."""
        a = np.clip(np.asarray(a, dtype=np.float64), self.grid_a[0], self.grid_a[-1])
        b = np.clip(np.asarray(b, dtype=np.float64), self.grid_b[0], self.grid_b[-1])
        i = np.clip(np.searchsorted(self.grid_a, a, side="right") - 1, 0, len(self.grid_a) - 2)
        j = np.clip(np.searchsorted(self.grid_b, b, side="right") - 1, 0, len(self.grid_b) - 2)
        shape = (-1,) + (1,) * (values.ndim - 2)
        wa = ((a - self.grid_a[i]) / (self.grid_a[i + 1] - self.grid_a[i])).reshape(shape)
        wb = ((b - self.grid_b[j]) / (self.grid_b[j + 1] - self.grid_b[j])).reshape(shape)
        return ((1 - wa) * (1 - wb) * values[i, j] + wa * (1 - wb) * values[i + 1, j]
                + (1 - wa) * wb * values[i, j + 1] + wa * wb * values[i + 1, j + 1])
