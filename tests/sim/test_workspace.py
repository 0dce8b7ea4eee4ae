"""The whole workspace is reachable with the handle upright, away from singularities."""

from __future__ import annotations

import json

import numpy as np
import typer
from typer.testing import CliRunner

from myoreach_sim.cli import register
from myoreach_sim.kinematics import HandleKinematics
from myoreach_sim.station import HANDLE_ROTATION
from myoreach_sim.workspace_check import check_workspace


def test_workspace_reachable_and_well_conditioned():
    report = check_workspace(step=0.05)
    assert report.condition.shape == (13, 7)  # borders included
    assert report.max_position_error < 1e-8
    assert report.table_contacts == 0
    assert report.worst_condition < 12.0
    # the worst point is at the workspace edge, farthest from the base
    assert abs(report.worst_xy[0]) == 0.3
    # the upright orientation was really reached (independent FK check at a corner)
    kin = HandleKinematics()
    p, r = kin.pose(report.q[0, 0])
    np.testing.assert_allclose(p[:2], [-0.3, -0.675], atol=1e-9)
    np.testing.assert_allclose(r, HANDLE_ROTATION, atol=1e-9)
    # one branch: neighbouring solutions are close (no elbow or wrist flips)
    assert np.abs(np.diff(report.q, axis=0)).max() < 0.5
    assert np.abs(np.diff(report.q, axis=1)).max() < 0.5


def test_robot_workspace_cli(tmp_path):
    app = typer.Typer()
    register(app)
    plot = tmp_path / "cond.png"
    result = CliRunner().invoke(app, ["robot-workspace", "--step", "0.1", "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["grid_points"] == 7 * 4
    assert out["worst_condition"] < 12.0
    assert plot.stat().st_size > 5_000
    bad = CliRunner().invoke(app, ["robot-workspace", "--step", "0"])
    assert bad.exit_code != 0
    assert "Traceback" not in bad.output
