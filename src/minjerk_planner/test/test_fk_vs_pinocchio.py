"""The planner's closed-form FK (minjerk_planner.kinematics.fkine) against Pinocchio on the URDF."""
import numpy as np
import pinocchio as pin

from minjerk_planner.kinematics import fkine
from puma_description import load_table
from puma_description.generate_urdf import URDF_FILE

TABLE = load_table()


def test_closed_form_fkine_matches_pinocchio_tool0():
    model = pin.buildModelFromUrdf(str(URDF_FILE))
    data = model.createData()
    fid = model.getFrameId("tool0")
    rng = np.random.default_rng(1988)
    q = rng.uniform(TABLE.q_min, TABLE.q_max, (200, 6))
    T = fkine(q, TABLE)  # vectorised: (200, 4, 4)
    assert T.shape == (200, 4, 4)
    err = 0.0
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, q[k])
        err = max(err, np.abs(T[k] - data.oMf[fid].homogeneous).max())
    print(f"planner fkine vs Pinocchio tool0: max |err| = {err:.3g}")
    assert err < 1e-8


def test_tool_offset_agrees():
    """A nonzero tool_xyz: the URDF's tool0 and the planner's tool point move together."""
    import dataclasses

    from puma_description.generate_urdf import urdf_from_table

    table = dataclasses.replace(TABLE, tool_xyz=np.array([0.01, -0.02, 0.1]))
    model = pin.buildModelFromXML(urdf_from_table(table))
    data = model.createData()
    fid = model.getFrameId("tool0")
    q = np.random.default_rng(6).uniform(TABLE.q_min, TABLE.q_max, (50, 6))
    T = fkine(q, table)
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, q[k])
        np.testing.assert_allclose(T[k], data.oMf[fid].homogeneous, atol=1e-12)
