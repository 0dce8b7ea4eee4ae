"""Cached isometric activations on a grid (hand position x force direction x force magnitude).

Static optimisation for a hand force costs about 1 ms; live generation needs activations at
2000 Hz. The grid solves it once per node at start-up (about 1 s for the default grid) and
interpolates: bilinear in the hand position, linear (periodic) in the force direction and
linear in the magnitude (exactly homogeneous below saturation: activations scale with force).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from myoreach.patient.arm_model import ArmModel, ArmModelError, arm_xml_text, load_arm_model
from myoreach.patient.ik import ArmPlacement, solve_hand_posture
from myoreach.patient.static_opt import activations_for_torque, isometric_torque

FloatArray = npt.NDArray[np.float64]

#: Version of the table layout; part of the cache fingerprint, with the text of the arm model
#: and of the modules that fill the table (``_MODEL_MODULES``), so that any change to the
#: model, its calibration, the IK or the static optimisation invalidates every cache.
GRID_VERSION = 2
#: Where a station caches the default grid, relative to its data directory (one file for
#: every process and the dashboard).
GRID_CACHE: Path = Path("cache") / "activation_grid.npz"


@dataclass(frozen=True)
class GridSpec:
    """Nodes of the activation grid.

    Attributes:
        xs: Hand x positions [m] (robot frame), increasing.
        ys: Hand y positions [m], increasing.
        n_angles: Number of force directions over 360 deg (angle 0 = +y, clockwise).
        magnitudes: Force magnitudes [N], increasing, > 0 (0 N gives zero activation).
    """

    xs: tuple[float, ...] = (-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3)
    ys: tuple[float, ...] = (-0.675, -0.525, -0.375)
    n_angles: int = 24
    magnitudes: tuple[float, ...] = (12.5, 25.0)


def direction_angle(force_xy: npt.ArrayLike) -> FloatArray:
    """Clockwise angle from +y of force vectors (..., 2) [rad] in [0, 2 pi)."""
    f = np.asarray(force_xy, dtype=np.float64)
    return np.mod(np.arctan2(f[..., 0], f[..., 1]), 2 * np.pi)


@dataclass
class ActivationGrid:
    """Isometric activations ``table`` (nx, ny, n_angles, n_mag, 11) and their interpolation."""

    spec: GridSpec
    table: FloatArray
    placement: ArmPlacement = field(default_factory=ArmPlacement)

    @classmethod
    def build(
        cls,
        arm: ArmModel | None = None,
        spec: GridSpec | None = None,
        placement: ArmPlacement | None = None,
    ) -> ActivationGrid:
        """Solve the static optimisation at every node (about 1 s for the default grid).

        The table is always solved for the right arm (nodes in right-arm coordinates); a
        left-side placement mirrors positions and forces in :meth:`activations`.
        """
        arm = arm or load_arm_model()
        spec = spec or GridSpec()
        placement = placement or ArmPlacement()
        right = replace(placement, side="right")
        angles = np.arange(spec.n_angles) * 2 * np.pi / spec.n_angles
        table = np.zeros((len(spec.xs), len(spec.ys), spec.n_angles, len(spec.magnitudes), 11))
        for i, x in enumerate(spec.xs):
            for j, y in enumerate(spec.ys):
                post = solve_hand_posture(arm, (x, y), right)
                q = post.q
                for k, th in enumerate(angles):
                    u = np.array([np.sin(th), np.cos(th)])
                    for m, mag in enumerate(spec.magnitudes):
                        tau = isometric_torque(arm, q, mag * u, post.R_seat_model)
                        table[i, j, k, m] = activations_for_torque(arm, q, tau).activation
        return cls(spec=spec, table=table, placement=placement)

    def _padded(self) -> FloatArray:
        """The table with a zero-force layer in front of the magnitudes (cached)."""
        pad = getattr(self, "_pad", None)
        if pad is None or pad.shape[3] != self.table.shape[3] + 1:
            zero = np.zeros_like(self.table[:, :, :, :1])
            pad = np.concatenate([zero, self.table], axis=3)
            self._pad = pad
        return pad

    def for_side(self, side: Literal["right", "left"]) -> ActivationGrid:
        """The same table for the ``"right"`` or ``"left"`` arm (no re-solving: mirror image)."""
        return ActivationGrid(
            spec=self.spec, table=self.table, placement=replace(self.placement, side=side)
        )

    def fingerprint(self) -> str:
        """Hash of what the table depends on: the arm model file, the grid and the placement."""
        return grid_fingerprint(self.spec, self.placement)

    def save(self, path: Path) -> None:
        """Write the table and its fingerprint to ``path`` (``.npz``, via a rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp.npz")  # processes may race
        np.savez(tmp, table=self.table, fingerprint=np.str_(self.fingerprint()))
        tmp.replace(path)

    @classmethod
    def load_or_build(
        cls,
        path: Path | None,
        spec: GridSpec | None = None,
        placement: ArmPlacement | None = None,
    ) -> ActivationGrid:
        """The grid cached at ``path`` if its fingerprint matches, else built (and saved).

        A cache from another model version, grid or placement is rebuilt, never reused.
        """
        spec = spec or GridSpec()
        placement = placement or ArmPlacement()
        want = grid_fingerprint(spec, placement)
        if path is not None and Path(path).is_file():
            try:
                with np.load(path, allow_pickle=False) as z:
                    if str(z["fingerprint"]) == want:
                        return cls(spec=spec, table=np.array(z["table"]), placement=placement)
            except (OSError, KeyError, ValueError, TypeError, AttributeError):
                pass  # unreadable cache or an old bare-table .npy: rebuild it
        grid = cls.build(spec=spec, placement=placement)
        if path is not None:
            grid.save(Path(path))
        return grid

    def activations(self, hand_xy: npt.ArrayLike, force_xy: npt.ArrayLike) -> FloatArray:
        """Activations (n, 11) for hand positions (n, 2) [m] and hand forces (n, 2) [N].

        Positions outside the grid are clamped to its edge; forces above the largest grid
        magnitude are extrapolated linearly and activations clipped to [0, 1]. Positions and
        forces are in the robot frame whichever arm works (see ``ArmPlacement.side``).
        """
        p = np.atleast_2d(np.asarray(hand_xy, dtype=np.float64))
        f = np.atleast_2d(np.asarray(force_xy, dtype=np.float64))
        if p.shape[-1] != 2 or f.shape[-1] != 2:
            raise ArmModelError("hand_xy and force_xy must be (n, 2)")
        p, f = np.broadcast_arrays(p, f)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(f))):
            raise ArmModelError("hand_xy and force_xy must be finite")
        if self.placement.side == "left":  # mirror image of the right arm about x = 0
            flip = np.array([-1.0, 1.0])
            p, f = p * flip, f * flip
        s = self.spec
        na = s.n_angles
        ang = direction_angle(f) * na / (2 * np.pi)
        a0 = np.floor(ang).astype(int) % na
        aw = ang - np.floor(ang)
        a1 = (a0 + 1) % na
        mag = np.hypot(f[:, 0], f[:, 1])
        mags = np.concatenate([[0.0], np.asarray(s.magnitudes)])
        mi, mw = _bracket(mags, mag, extrapolate=True)
        tab = self._padded()
        if np.all(p == p[0]):
            # one hand position (the live case): interpolate in space once
            xi, xw = _bracket(np.asarray(s.xs), p[:1, 0])
            yi, yw = _bracket(np.asarray(s.ys), p[:1, 1])
            x0, y0 = int(xi[0]), int(yi[0])
            x1, y1 = min(x0 + 1, len(s.xs) - 1), min(y0 + 1, len(s.ys) - 1)  # 1-node axes
            sub = (
                (1 - xw[0]) * (1 - yw[0]) * tab[x0, y0]
                + xw[0] * (1 - yw[0]) * tab[x1, y0]
                + (1 - xw[0]) * yw[0] * tab[x0, y1]
                + xw[0] * yw[0] * tab[x1, y1]
            )
            out = np.zeros((p.shape[0], tab.shape[-1]))
            for ai, wa in ((a0, 1 - aw), (a1, aw)):
                for dm, wm in ((0, 1 - mw), (1, mw)):
                    out += (wa * wm)[:, None] * sub[ai, mi + dm]
            return np.clip(out, 0.0, 1.0)
        xi, xw = _bracket(np.asarray(s.xs), p[:, 0])
        yi, yw = _bracket(np.asarray(s.ys), p[:, 1])
        out = np.zeros((p.shape[0], tab.shape[-1]))
        for dx, wx in ((0, 1 - xw), (1, xw)):
            for dy, wy in ((0, 1 - yw), (1, yw)):
                for ai, wa in ((a0, 1 - aw), (a1, aw)):
                    for dm, wm in ((0, 1 - mw), (1, mw)):
                        w = (wx * wy * wa * wm)[:, None]
                        ix = np.minimum(xi + dx, len(s.xs) - 1)
                        iy = np.minimum(yi + dy, len(s.ys) - 1)
                        out += w * tab[ix, iy, ai, mi + dm]
        return np.clip(out, 0.0, 1.0)


#: Modules of ``myoreach.patient`` whose source the table depends on.
_MODEL_MODULES = ("arm_model.py", "ik.py", "static_opt.py", "activation_grid.py")


def model_source_text() -> str:
    """The arm model file and the source of ``_MODEL_MODULES``, concatenated."""
    pkg = resources.files("myoreach.patient")
    parts = [arm_xml_text()]
    parts += [pkg.joinpath(m).read_text(encoding="utf-8") for m in _MODEL_MODULES]
    return "\n".join(parts)


def grid_fingerprint(spec: GridSpec, placement: ArmPlacement) -> str:
    """SHA-256 (hex, 16 chars) of GRID_VERSION, the model source (``model_source_text``),
    the grid spec and the placement."""
    h = hashlib.sha256(f"{GRID_VERSION}\n{model_source_text()}".encode())
    h.update(json.dumps([asdict(spec), asdict(placement)], sort_keys=True).encode())
    return h.hexdigest()[:16]


def _bracket(
    nodes: FloatArray, v: FloatArray, extrapolate: bool = False
) -> tuple[npt.NDArray[np.int_], FloatArray]:
    """Lower node index and weight of the upper node for linear interpolation on ``nodes``."""
    if nodes.size == 1:
        return np.zeros(v.shape, dtype=int), np.zeros_like(v)
    vv = v if extrapolate else np.clip(v, nodes[0], nodes[-1])
    idx = np.clip(np.searchsorted(nodes, vv, side="right") - 1, 0, nodes.size - 2)
    w = (vv - nodes[idx]) / (nodes[idx + 1] - nodes[idx])
    if not extrapolate:
        w = np.clip(w, 0.0, 1.0)
    return idx, w
