"""Bow-string geometry: which strings the hair touches, where, and where it must lie to sound
a string (or a double stop) without touching the others.

Strings are the segments between the sites ``string_<S>_nut`` and ``string_<S>_bridge``; the
hair is the segment between ``bow_hair_frog`` and ``bow_hair_tip``. The hair touches a string
when its centre line passes within :data:`CONTACT_TOLERANCE` of the string's centre line. At
the bridge the strings lie on an arc, so the bow lies on one string only when it is tilted to
the arc's tangent there: the bow plane rotates from string to string.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import ViolinistError
from violinist.models.music import STRINGS
from violinist.sim.mjcf import HAIR_FROG_SITE, HAIR_TIP_SITE, named_id

CONTACT_TOLERANCE = 0.0015
"""Hair-to-string centre-line distance (m) that counts as touching. With the hair resting on a
string (distance = string radius + hair half-thickness, 0.4-0.65 mm) its neighbours lie
2.2-2.4 mm away at the default bowing point, so 1.5 mm separates the two with ~1 mm margin."""
DEFAULT_BRIDGE_DISTANCE = 0.03
"""Usual bowing point (m from the bridge along the string): between bridge and fingerboard."""

STICK_FROG_SITE = "bow_frog"
STICK_TIP_SITE = "bow_tip"
BOW_TARGET_WEIGHTS: dict[str, float] = {HAIR_FROG_SITE: 1.0, HAIR_TIP_SITE: 1.0,
                                        STICK_FROG_SITE: 0.02}
"""IK weights for :func:`bow_targets`: the hair line must be met; the stick's end only steers
the bow's roll about its axis (stick above the hair, away from the strings)."""


class BowError(ViolinistError):
    """A bowing request that cannot be met (unknown or non-adjacent strings, bad position)."""


@dataclass(frozen=True)
class BowContact:
    """How the hair meets the strings in one pose.

    ``strings``: strings touched, nearest first (empty when none); ``distances``: hair-to-string
    centre-line distance per string (m); ``nearest``: the closest string; ``position``: the
    contact point along the hair, 0 at the frog .. 1 at the tip, for the nearest string;
    ``bridge_distance``: from the bridge to that point along the nearest string (m);
    ``angle``: between the hair and the nearest string (degrees, 90 = perpendicular).
    """

    strings: tuple[str, ...]
    distances: dict[str, float]
    nearest: str
    position: float
    bridge_distance: float
    angle: float

    @property
    def touching(self) -> bool:
        return bool(self.strings)


def string_segments(model: mujoco.MjModel, data: mujoco.MjData
                    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World (nut, bridge) end points, each (3,) metres, of every string, from ``data``'s
    current kinematics."""
    out = {}
    for s in STRINGS:
        nut = data.site_xpos[_site(model, f"string_{s}_nut")].copy()
        bridge = data.site_xpos[_site(model, f"string_{s}_bridge")].copy()
        out[s] = (nut, bridge)
    return out


def hair_segment(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """World (frog end, tip end) of the hair, each (3,) metres."""
    return (data.site_xpos[_site(model, HAIR_FROG_SITE)].copy(),
            data.site_xpos[_site(model, HAIR_TIP_SITE)].copy())


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                     ) -> tuple[float, float, float]:
    """Closest approach of segments p0-p1 and q0-q1: (distance, s on p in [0,1], t on q)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0) if denom > 1e-18 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, np.clip(-c / a, 0.0, 1.0)
    elif t > 1.0:
        t, s = 1.0, np.clip((b - c) / a, 0.0, 1.0)
    gap = (p0 + s * d1) - (q0 + t * d2)
    return float(np.linalg.norm(gap)), float(s), float(t)


def bow_contact(model: mujoco.MjModel, data: mujoco.MjData, *,
                tolerance: float = CONTACT_TOLERANCE) -> BowContact:
    """Measure the hair against the four strings in ``data``'s current kinematics."""
    h0, h1 = hair_segment(model, data)
    segments = string_segments(model, data)
    dist, hair_s, string_t = {}, {}, {}
    for name, (nut, bridge) in segments.items():
        d, s, t = segment_distance(h0, h1, bridge, nut)
        dist[name], hair_s[name], string_t[name] = d, s, t
    order = sorted(STRINGS, key=lambda n: dist[n])
    nearest = order[0]
    nut, bridge = segments[nearest]
    hair_dir = _unit(h1 - h0)
    string_dir = _unit(nut - bridge)
    angle = float(np.degrees(np.arccos(np.clip(abs(hair_dir @ string_dir), 0.0, 1.0))))
    return BowContact(
        strings=tuple(n for n in order if dist[n] <= tolerance),
        distances=dist,
        nearest=nearest,
        position=hair_s[nearest],
        bridge_distance=float(string_t[nearest] * np.linalg.norm(nut - bridge)),
        angle=angle,
    )


def bowing_frame(model: mujoco.MjModel, data: mujoco.MjData, strings: Sequence[str],
                 bridge_distance: float = DEFAULT_BRIDGE_DISTANCE
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where and how the hair must lie to sound ``strings`` (one, or two adjacent).

    Returns world ``contact_point`` (3,) m: the hair's centre line there rests on the string(s)
    ``bridge_distance`` from the bridge; ``bow_direction`` (3,): unit, frog -> tip,
    perpendicular to the strings and tilted to the arc of the strings (its tangent for one
    string, the chord for two), pointing from the E side toward the G side; ``hair_normal``
    (3,): unit, perpendicular to both, from the strings out toward the stick.
    """
    idx = _string_indices(strings)
    if not 0.0 < bridge_distance < 0.5 * _string_length(model, data, STRINGS[idx[0]]):
        raise BowError(f"bridge distance {bridge_distance} m is off the bowing region")
    segments = string_segments(model, data)
    points, radii = [], []
    for s in STRINGS:
        nut, bridge = segments[s]
        points.append(bridge + bridge_distance * _unit(nut - bridge))
        radii.append(float(model.geom_size[_geom(model, f"string_{s}"), 0]))
    points = np.array(points)
    # Work in the cross-section plane perpendicular to the sounding string(s).
    along = _unit(sum(_unit(segments[STRINGS[i]][0] - segments[STRINGS[i]][1]) for i in idx))
    flat = points - np.outer(points @ along, along)
    top = data.xmat[_body(model, "violin")].reshape(3, 3)[:, 2]
    across = flat[0] - flat[-1]  # E side -> G side
    if len(idx) == 1:
        i = idx[0]
        trio = (max(i - 1, 0) if i < len(STRINGS) - 1 else i - 2)
        centre = _circle_centre(flat[trio], flat[trio + 1], flat[trio + 2])
        normal = _unit(flat[i] - centre)
        point = points[i]
        radius = radii[i]
    else:
        i, j = idx
        chord = flat[i] - flat[j]
        normal = _unit(np.cross(along, chord))
        point = 0.5 * (points[i] + points[j])
        radius = 0.5 * (radii[i] + radii[j])
    if normal @ top < 0:
        normal = -normal
    direction = _unit(np.cross(normal, along))
    if direction @ across < 0:
        direction = -direction
    hair_half = float(model.geom_size[_geom(model, "bow_hair"), 2])
    contact = point + (radius + hair_half) * normal
    return contact, direction, normal


def bow_targets(model: mujoco.MjModel, data: mujoco.MjData, strings: Sequence[str],
                position: float, bridge_distance: float = DEFAULT_BRIDGE_DISTANCE
                ) -> dict[str, np.ndarray]:
    """IK targets (world, (3,) m) that put hair position ``position`` (0 frog .. 1 tip) on
    :func:`bowing_frame`'s contact point: the two hair ends and the stick's frog end (use
    :data:`BOW_TARGET_WEIGHTS`)."""
    if not 0.0 <= position <= 1.0:
        raise BowError(f"bow position must be in [0, 1], got {position}")
    contact, direction, normal = bowing_frame(model, data, strings, bridge_distance)
    frog_site, tip_site = _site(model, HAIR_FROG_SITE), _site(model, HAIR_TIP_SITE)
    stick_site = _site(model, STICK_FROG_SITE)
    length = float(np.linalg.norm(model.site_pos[tip_site] - model.site_pos[frog_site]))
    hair_frog = contact - position * length * direction
    # The bow frame: x along the stick toward the tip, z from the hair to the stick.
    rot = np.column_stack([direction, np.cross(normal, direction), normal])
    stick_offset = model.site_pos[stick_site] - model.site_pos[frog_site]
    return {
        HAIR_FROG_SITE: hair_frog,
        HAIR_TIP_SITE: hair_frog + length * direction,
        STICK_FROG_SITE: hair_frog + rot @ stick_offset,
    }


def string_point(model: mujoco.MjModel, data: mujoco.MjData, string: str,
                 fraction: float) -> np.ndarray:
    """World point (3,) on ``string`` at ``fraction`` of its length from the nut (0) to the
    bridge (1): where a finger stops it to sound 1/(1 - fraction) times its open frequency."""
    _string_indices([string])
    if not 0.0 <= fraction <= 1.0:
        raise BowError(f"string fraction must be in [0, 1], got {fraction}")
    nut, bridge = string_segments(model, data)[string]
    return nut + fraction * (bridge - nut)


# --- helpers ------------------------------------------------------------------------------
def _string_indices(strings: Sequence[str]) -> tuple[int, ...]:
    if isinstance(strings, str):
        strings = (strings,)
    unknown = [s for s in strings if s not in STRINGS]
    if unknown or not strings:
        raise BowError(f"strings must be among {STRINGS}, got {tuple(strings)}")
    idx = tuple(sorted({STRINGS.index(s) for s in strings}))
    if len(idx) > 2 or (len(idx) == 2 and idx[1] - idx[0] != 1):
        raise BowError(f"the bow sounds one string or two adjacent ones, not {tuple(strings)}")
    return idx


def _string_length(model: mujoco.MjModel, data: mujoco.MjData, string: str) -> float:
    nut, bridge = string_segments(model, data)[string]
    return float(np.linalg.norm(nut - bridge))


def _circle_centre(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Centre of the circle through three points in 3-D."""
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = n @ n
    if nn < 1e-18:
        raise BowError("strings are collinear at the bowing point: no arc to follow")
    return a + (np.cross(n, ab) * (ac @ ac) + np.cross(ac, n) * (ab @ ab)) / (2.0 * nn)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _site(model: mujoco.MjModel, name: str) -> int:
    return _named(model, mujoco.mjtObj.mjOBJ_SITE, name)


def _geom(model: mujoco.MjModel, name: str) -> int:
    return _named(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def _body(model: mujoco.MjModel, name: str) -> int:
    return _named(model, mujoco.mjtObj.mjOBJ_BODY, name)


def _named(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    return named_id(model, kind, name, BowError)


def bow_holder(model: mujoco.MjModel) -> str:
    """The name of the body the bow hangs from (the bow hand's fingers)."""
    frog = named_id(model, mujoco.mjtObj.mjOBJ_SITE, STICK_FROG_SITE, BowError)
    return model.body(int(model.body_parentid[model.site_bodyid[frog]])).name


def stick_track(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bow's stick over poses ``qpos`` (T, nq): its frog end and its tip, (T, 2, 3) metres
    (sites ``bow_frog``, ``bow_tip``), and the bow body's world rotation (T, 3, 3) (x along the
    stick to the tip, z from the hair to the stick)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise BowError(f"poses must be (T, {model.nq}), got {qpos.shape}")
    sites = [named_id(model, mujoco.mjtObj.mjOBJ_SITE, n, BowError)
             for n in (STICK_FROG_SITE, STICK_TIP_SITE)]
    body = int(model.site_bodyid[sites[0]])
    data = mujoco.MjData(model)
    ends = np.empty((len(qpos), 2, 3))
    rotations = np.empty((len(qpos), 3, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        ends[t] = data.site_xpos[sites]
        rotations[t] = data.xmat[body].reshape(3, 3)
    return ends, rotations
