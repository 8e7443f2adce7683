"""MuJoCo violinist: body model, kinematics and IK, performer, synthesis, rendering, checks.

Import this package before ``mujoco`` anywhere: it sets ``MUJOCO_GL=egl`` when unset.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
