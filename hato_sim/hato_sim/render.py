"""Offscreen RGB-D rendering that reads colour and depth from one render pass.

mujoco.Renderer renders twice for colour and depth; on a CPU (Mesa llvmpipe) that doubles the
dominant cost of a camera frame, so this renders once and reads both buffers.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np


class RgbdRenderer:
    """Renders the model's named cameras at one resolution; call close() when done."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int, max_geom: int = 2000):
        os.environ.setdefault("MUJOCO_GL", "egl")
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"camera size {height}x{width} exceeds the offscreen buffer "
                             f"{model.vis.global_.offheight}x{model.vis.global_.offwidth}")
        self.model = model
        self.height, self.width = int(height), int(width)
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._z = np.empty((self.height, self.width), dtype=np.float32)
        extent = float(model.stat.extent)
        self._near = float(model.vis.map.znear) * extent
        self._far = float(model.vis.map.zfar) * extent

    def render(self, data: mujoco.MjData, camera_id: int,
               depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Colour (HxWx3 uint8) and metric depth along the optical axis (HxW float32, metres)."""
        if self._con is None:
            raise RuntimeError("renderer is closed")
        self._gl.make_current()
        self._cam.fixedcamid = int(camera_id)
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, self._z if depth else None, self._rect, self._con)
        rgb = np.flipud(self._rgb).copy()
        if not depth:
            return rgb, None
        # window depth (0..1) -> distance, as for a standard OpenGL perspective projection
        z = np.flipud(self._z)
        n, f = self._near, self._far
        dist = n / (1.0 - z * (1.0 - n / f))
        return rgb, dist.astype(np.float32)

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
            self._gl.free()
