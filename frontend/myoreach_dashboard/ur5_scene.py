"""The UR5 in a viser scene: the URDF's collision meshes (STL), posed by Pinocchio.

``viser.extras.ViserUrdf`` needs ``yourdfpy``, which is not among the project's dependencies;
Pinocchio already parses the same URDF (:func:`myoreach_sim.ur5_model.load_pinocchio`) and
its coal geometry holds the mesh vertices and triangles, so the meshes come from there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin
import viser
from numpy.typing import NDArray

from myoreach_sim.ur5_model import HANDLE_LENGTH, load_pinocchio

ARM_COLOR = (170, 180, 195)
HANDLE_COLOR = (60, 60, 70)


def _wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    return np.asarray(pin.Quaternion(rotation).coeffs())[[3, 0, 1, 2]]


@dataclass(frozen=True)
class LinkMesh:
    """One link's mesh in its own frame: vertices (n, 3) [m], faces (m, 3) int."""

    index: int
    name: str
    vertices: NDArray[np.float32]
    faces: NDArray[np.int32]


@lru_cache(maxsize=1)
def ur5_meshes() -> tuple[LinkMesh, ...]:
    """The collision meshes of the UR5's links (read once); primitive shapes are left out."""
    robot = load_pinocchio()
    meshes = []
    for index, g in enumerate(robot.collision.geometryObjects):
        geom = g.geometry
        if not hasattr(geom, "vertices"):
            continue  # the URDF's 1 cm ee_link box
        vertices = np.asarray(geom.vertices(), dtype=np.float32) * np.asarray(
            g.meshScale, dtype=np.float32
        )
        faces = np.array(
            [[geom.tri_indices(i)[k] for k in range(3)] for i in range(geom.num_tris)],
            dtype=np.int32,
        )
        meshes.append(LinkMesh(index, g.name, vertices, faces))
    return tuple(meshes)


class Ur5Scene:
    """UR5 mesh nodes under ``root`` in ``scene``; :meth:`update` poses them for joints q."""

    def __init__(self, scene: viser.SceneApi, root: str = "/ur5") -> None:
        robot = load_pinocchio()
        self._model = robot.model
        self._data = robot.model.createData()
        self._geom = robot.collision
        self._gdata = pin.GeometryData(robot.collision)
        self._handle_frame = robot.handle_frame_id
        self.nodes = [
            (
                m.index,
                scene.add_mesh_simple(
                    f"{root}/{m.name}", m.vertices, m.faces, color=ARM_COLOR, flat_shading=False
                ),
            )
            for m in ur5_meshes()
        ]
        self.handle = scene.add_cylinder(
            f"{root}/handle", radius=0.015, height=HANDLE_LENGTH, color=HANDLE_COLOR
        )
        self.q: NDArray[np.float64] | None = None

    def update(self, q: NDArray[np.float64]) -> None:
        """Pose every link for joint positions ``q`` (6,) [rad]."""
        q = np.asarray(q, dtype=np.float64)
        if self.q is not None and np.allclose(q, self.q, atol=1e-5):
            return
        self.q = q.copy()
        pin.framesForwardKinematics(self._model, self._data, q)
        pin.updateGeometryPlacements(self._model, self._data, self._geom, self._gdata)
        for index, node in self.nodes:
            placement = self._gdata.oMg[index]
            node.position = placement.translation
            node.wxyz = _wxyz(placement.rotation)
        grip = self._data.oMf[self._handle_frame]
        # The handle runs from the flange down to the grip along the tool z axis.
        self.handle.position = grip.translation - 0.5 * HANDLE_LENGTH * grip.rotation[:, 2]
        self.handle.wxyz = _wxyz(grip.rotation)
