"""Off-screen MuJoCo frames: one kept ``mujoco.Renderer`` per env, a fixed camera, cheap on Mesa.

Frames are drawn without multisampling, shadows or reflections, and with the visual-only
meshes coarsened (``simplify_visual_meshes``): on Mesa's CPU rasteriser (this project's
machines have no GPU) these make a 320x240 frame of the Panda scenes 5-8x cheaper. The
renderer is usable from any thread, one at a time. EGL is used when ``MUJOCO_GL`` is unset.
"""

from __future__ import annotations

import atexit
import os
import threading
import weakref
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


@dataclass(frozen=True)
class FreeCamera:
    """A fixed MuJoCo free camera (look-at point, distance, azimuth, elevation in degrees)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


_OPEN_FRAMES: weakref.WeakSet[MujocoFrames] = weakref.WeakSet()


def _ensure_egl() -> None:
    """Use EGL even when mujoco was imported before ``MUJOCO_GL`` was set (it reads it once).

    An explicit ``MUJOCO_GL`` at mujoco's import is respected; an unset one would mean GLFW,
    which needs a display this machine kind does not have.
    """
    from mujoco import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) == "" and os.environ.get("MUJOCO_GL") == "egl":
        from mujoco.egl import GLContext as EGLContext

        gl_context.GLContext = EGLContext


def _close_open_frames() -> None:
    # Renderers left to interpreter teardown raise EGL errors from Renderer.__del__.
    for frames in list(_OPEN_FRAMES):
        frames.close()


def simplify_visual_meshes(model: mujoco.MjModel, cell: float) -> tuple[int, int]:
    """Coarsen the visual-only meshes (vertex clustering on a ``cell``-metre grid), in place.

    On Mesa's CPU rasteriser the Panda's ~170k visual triangles are most of a frame's cost;
    clustered to ~2 pixels per cell the arm looks the same in a clip and draws ~1.7x faster.
    Faces keep original vertices, normals and texture coordinates; meshes that any
    colliding geom uses are left alone, so physics is untouched. Returns (faces before, after).
    """
    visual: set[int] = set()
    colliding: set[int] = set()
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            solid = model.geom_contype[g] or model.geom_conaffinity[g]
            (colliding if solid else visual).add(int(model.geom_dataid[g]))
    before = after = 0
    for i in sorted(visual - colliding):
        va, vn = model.mesh_vertadr[i], model.mesh_vertnum[i]
        fa, fn = model.mesh_faceadr[i], model.mesh_facenum[i]
        cells = np.floor(model.mesh_vert[va : va + vn] / cell).astype(np.int64)
        # one integer per cell (x, y, z offset to 0 and mixed by the spans: one-to-one),
        # so that np.unique sorts integers, not rows (~10x faster); each vertex still maps
        # to the first vertex of its cell, whatever order the cells are sorted in
        cells -= cells.min(axis=0)
        span = cells.max(axis=0) + 1
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        faces = first[inverse.reshape(-1)][model.mesh_face[fa : fa + fn]]
        keep = (
            (faces[:, 0] != faces[:, 1])
            & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2])
        )
        k = int(keep.sum())
        if k < 12:  # a small part would vanish: leave it whole
            before, after = before + int(fn), after + int(fn)
            continue
        model.mesh_face[fa : fa + k] = faces[keep]
        model.mesh_facenormal[fa : fa + k] = model.mesh_facenormal[fa : fa + fn][keep]
        if model.mesh_texcoordadr[i] >= 0:
            model.mesh_facetexcoord[fa : fa + k] = model.mesh_facetexcoord[fa : fa + fn][keep]
        model.mesh_facenum[i] = k
        before, after = before + int(fn), after + k
    return before, after


class MujocoFrames:
    """One off-screen ``mujoco.Renderer`` kept open for the env's life, with a fixed camera.

    It draws the model's meshes as they are: coarsen the visual ones first, if wanted
    (``simplify_visual_meshes``; the arm tasks' ``prepare_frames``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        size: tuple[int, int],
        camera: FreeCamera,
        samples: int = 0,
    ) -> None:
        width, height = size
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        _ensure_egl()
        model.vis.quality.offsamples = samples  # multisampling: 4 costs ~2.5x a frame on Mesa
        self._lock = threading.Lock()
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        # Shadows and reflections cost most of a CPU (Mesa) frame and add little to a clip.
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._option.geomgroup[0] = 0  # robosuite's collision geoms; visuals are group 1
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = camera.lookat
        self._camera.distance = camera.distance
        self._camera.azimuth = camera.azimuth
        self._camera.elevation = camera.elevation
        self._release_context()
        if not _OPEN_FRAMES:
            # Registered after mujoco.egl's own exit hook, so it runs before EGL shuts down.
            atexit.unregister(_close_open_frames)
            atexit.register(_close_open_frames)
        _OPEN_FRAMES.add(self)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """One frame; callable from any thread (one at a time: the GL context is shared)."""
        with self._lock:
            try:
                self._renderer.update_scene(data, camera=self._camera, scene_option=self._option)
                return self._renderer.render().copy()
            finally:  # (a failed frame must not leave the context current on this thread)
                self._release_context()

    def _release_context(self) -> None:
        # An EGL context stays current to the thread that used it last, and no other thread
        # can then take it: let go after each frame so e.g. a server's worker threads can.
        context = getattr(self._renderer, "_gl_context", None)
        if type(context).__module__.startswith("mujoco.egl"):
            from mujoco import egl

            egl.EGL.eglMakeCurrent(
                egl.EGL_DISPLAY,
                egl.EGL.EGL_NO_SURFACE,
                egl.EGL.EGL_NO_SURFACE,
                egl.EGL.EGL_NO_CONTEXT,
            )

    def close(self) -> None:
        if self._renderer is not None:
            with self._lock:
                context = getattr(self._renderer, "_gl_context", None)
                if context is not None:
                    context.make_current()  # free() releases the context of this thread
                self._renderer.close()
                self._renderer = None
