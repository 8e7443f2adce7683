"""violinist.sim.performer_setup: one set-up per body and bow setting (cached), its home placement
is the MJCF's home keyframe (the hair at mid-length on the A string), and its posture tables start
from that pose."""

from __future__ import annotations

import numpy as np

from violinist.models.music import STRINGS
from violinist.sim.bow import DEFAULT_BRIDGE_DISTANCE
from violinist.sim.performer_setup import performer_setup


def test_one_cached_set_up_per_setting_whose_home_is_the_keyframe():
    setup = performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0)
    assert performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0) is setup
    np.testing.assert_array_equal(setup.home, setup.model.key("home").qpos)
    string, position = setup.home_bow
    assert string == STRINGS.index("A") and abs(position - 0.5) < 0.02


def test_posture_tables_start_from_the_home_pose():
    setup = performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0)
    import mujoco

    data = mujoco.MjData(setup.model)
    data.qpos[:] = setup.home
    mujoco.mj_kinematics(setup.model, data)
    string, position = setup.home_bow
    # The home placement lies on (or within a cell of) the right table's grid: its elbow
    # posture is the home pose's elbow within a few millimetres.
    elbow = setup.right_table.postures(np.array([string]), np.array([position]))["right_elbow"]
    home_elbow = data.site_xpos[setup.model.site("right_elbow").id]
    assert np.linalg.norm(elbow[0] - home_elbow) < 0.005


def test_frog_limits_mark_where_the_clear_arm_still_holds_the_hair_on_the_string():
    import mujoco

    from violinist.sim.bow import bow_contact
    from violinist.sim.body import RIGHT_ARM_JOINTS
    from violinist.sim.ik import track_sites
    from violinist.sim.performer_setup import FROG_SWEEP_FROM
    from violinist.sim.posture_table import IK_TOLERANCE, TABLE_STEPS_PER_FRAME

    setup = performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0)
    limit = setup.frog_limit
    grid = setup.right_table.grid_a
    assert limit.shape == grid.shape
    assert np.all((limit >= 0.0) & (limit < FROG_SWEEP_FROM))
    # The E string lies furthest over the lower bout: the forearm meets the violin there first.
    assert limit[-1] == limit.max() and limit[-1] > limit[0]
    # At the limit of the A string (coordinate 2) a sweep from mid-bow ends on the string.
    i = int(np.flatnonzero(grid == 2.0)[0])
    u = np.linspace(0.5, limit[i], 40)
    s = np.full(u.size, 2.0)
    targets = setup.bow.targets(s, u, np.zeros(u.size))
    targets.update(setup.right_table.postures(s, u))
    track = track_sites(setup.model, targets, RIGHT_ARM_JOINTS, setup.home, tol=IK_TOLERANCE,
                        steps_per_frame=TABLE_STEPS_PER_FRAME, weights=setup.right_weights,
                        clearance=setup.right_clearance)
    data = mujoco.MjData(setup.model)
    data.qpos[:] = track[-1]
    mujoco.mj_kinematics(setup.model, data)
    contact = bow_contact(setup.model, data)
    assert "A" in contact.strings and abs(contact.position - limit[i]) < 0.02


def test_in_the_middle_positions_the_thumb_stays_under_the_neck_by_its_heel():
    """With the first finger past the neck's root (places 0.5 and 0.6 of the A-E and E lanes,
    seventh to ninth position), the table's thumb tip stays under the neck, on its side of
    the root: not carried along over the upper bout (without the heel target it lay 40-46 mm
    toward the E side at 0.5, and at 0.6 over the body, 57 mm above the top)."""
    import mujoco

    setup = performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0)
    model, data = setup.model, mujoco.MjData(setup.model)
    data.qpos[:] = setup.home
    mujoco.mj_kinematics(model, data)
    violin = model.body("violin").id
    origin, axes = data.xpos[violin], data.xmat[violin].reshape(3, 3)
    root = axes.T @ (data.site_xpos[model.site("violin_body_neck").id] - origin)
    for lane in (1.5, 3.0):
        for place in (0.5, 0.6):
            thumb = setup.left_table.postures(np.array([lane]), np.array([place]))
            x, y, z = axes.T @ (thumb["left_thumb_tip"][0] - origin)
            assert x > root[0], (lane, place, x)  # on the neck's side of its root
            assert abs(y) < 0.025 and z < 0.0, (lane, place, y, z)  # under the neck
