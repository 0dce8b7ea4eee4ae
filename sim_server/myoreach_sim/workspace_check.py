"""Reachability and conditioning of the workspace with the handle upright.

Solves the inverse kinematics (grip at height ``HANDLE_HEIGHT``, handle vertical) over a grid
of the 0.6 m x 0.3 m workspace, continuing each solution from its neighbour (one elbow-up
branch, as the arm moves), and records the 2-norm condition number of the 6x6 handle
Jacobian, the joint configurations and any collision of the arm with the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from myoreach.tasks import DEFAULT_WORKSPACE
from myoreach_sim.kinematics import HandleKinematics
from myoreach_sim.station import HANDLE_ROTATION, HOME_SEED_Q
from myoreach_sim.ur5_model import HANDLE_HEIGHT, WORKSPACE_CENTER, build_mujoco


@dataclass(frozen=True)
class WorkspaceReport:
    """Result of :func:`check_workspace`.

    Attributes:
        xs: grid x values (nx,) [m].
        ys: grid y values (ny,) [m].
        height: grip height [m].
        condition: cond(J) at each grid point (nx, ny).
        q: joint solutions (nx, ny, 6) [rad].
        worst_condition: the largest condition number over the grid.
        worst_xy: where it occurs (2,) [m].
        max_position_error: largest IK residual [m].
        table_contacts: grid points where the arm touches the table.
    """

    xs: np.ndarray
    ys: np.ndarray
    height: float
    condition: np.ndarray
    q: np.ndarray
    worst_condition: float
    worst_xy: np.ndarray
    max_position_error: float
    table_contacts: int


def check_workspace(step: float = 0.025, height: float = HANDLE_HEIGHT) -> WorkspaceReport:
    """Grid the workspace with spacing ``step`` [m] (borders included) at grip ``height`` [m].

    Raises:
        myoreach_sim.kinematics.IKError: a grid point is not reachable with the handle upright.
        ValueError: non-positive step.
    """
    if not (np.isfinite(step) and step > 0.0):
        raise ValueError(f"step must be a positive length [m], got {step}")
    kin = HandleKinematics()
    lo, hi = DEFAULT_WORKSPACE.lower, DEFAULT_WORKSPACE.upper
    xs = np.linspace(lo[0], hi[0], round((hi[0] - lo[0]) / step) + 1)
    ys = np.linspace(lo[1], hi[1], round((hi[1] - lo[1]) / step) + 1)
    model = build_mujoco(kin.robot)
    data = mujoco.MjData(model)
    table = model.geom("table").id
    cond = np.empty((xs.size, ys.size))
    qs = np.empty((xs.size, ys.size, 6))
    centre = np.array([WORKSPACE_CENTER[0], WORKSPACE_CENTER[1], height])
    q_row = kin.inverse(centre, HANDLE_ROTATION, HOME_SEED_Q)
    max_err = 0.0
    contacts = 0
    # Start the sweep at the column nearest the centre and continue outward, so every
    # solution is seeded by a neighbour on the same branch.
    order_x = np.argsort(np.abs(xs - WORKSPACE_CENTER[0]), kind="stable")
    order_y = np.argsort(np.abs(ys - WORKSPACE_CENTER[1]), kind="stable")
    col_seed = {int(order_x[0]): q_row}
    for i in order_x:
        seed = col_seed.get(int(i))
        if seed is None:
            nearest = min(col_seed, key=lambda k: abs(k - int(i)))
            seed = col_seed[nearest]
        q = seed
        for j in order_y:
            target = np.array([xs[i], ys[j], height])
            q = kin.inverse(target, HANDLE_ROTATION, q)
            if j == order_y[0]:
                col_seed[int(i)] = q
            p, _ = kin.pose(q)
            max_err = max(max_err, float(np.linalg.norm(p - target)))
            qs[i, j] = q
            cond[i, j] = np.linalg.cond(kin.jacobian(q))
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            contacts += int(
                any(
                    table in (data.contact[k].geom1, data.contact[k].geom2)
                    for k in range(data.ncon)
                )
            )
    k = int(np.argmax(cond))
    iw, jw = np.unravel_index(k, cond.shape)
    return WorkspaceReport(
        xs=xs,
        ys=ys,
        height=height,
        condition=cond,
        q=qs,
        worst_condition=float(cond[iw, jw]),
        worst_xy=np.array([xs[iw], ys[jw]]),
        max_position_error=max_err,
        table_contacts=contacts,
    )
