"""Off-screen rendering of glowing marker spheres with pyrender on OSMesa.

This module is the one place that sets ``PYOPENGL_PLATFORM=osmesa`` (before OpenGL is first
imported) and works around two pyrender-under-OSMesa problems (measured; see README.md, "Choices worth knowing"):

* the shader-program cache keys on the current GL context, which OSMesa returns as a new object
  each time, so the cache never hits (a new program per draw: memory grows, frames slow down).
  `_StableProgramCache` keys on the shader files and defines only — each renderer owns exactly
  one context, so that key is unique;
* OSMesa's platform reports no framebuffer support, so pyrender skips its 4× MSAA framebuffer
  and draws without anti-aliasing; reporting support enables the framebuffer path.

For speed (llvmpipe does all of this on the CPU) the framebuffers are configured here rather than
by pyrender: one 8-bit red channel instead of RGBA (the marker layer is a coverage mask), a
multisampled depth buffer only where it is needed, and back faces culled. The MSAA resolve blits
only the pixel boxes around the spheres into a cleared buffer, and one red channel is read back
with no depth: pyrender's own readback reads RGBA and depth and linearises the depth in numpy
(~10 ms a 640×480 frame), and depth from an orthographic camera is wrong anyway — occlusion comes
from the 3-D geometry (`synth`). Measured at 640×480 with 26 spheres: 16 → 7.4 ms of CPU a frame.

Spheres use ``RenderFlags.FLAT`` with a white float base colour, so a rendered pixel's value is
exactly the sphere's coverage of that pixel (0–255): the marker layer is an alpha mask that
`synth` blends over the background. The camera is the orthographic camera of `biomotion.camera`:
pyrender's camera looks along its −Z axis, so its pose has columns (r, u, −d, C − D·d).
"""

from __future__ import annotations

import ctypes.util
import os

import numpy as np

from ..camera import OrthoCamera
from ..errors import BiomotionError

__all__ = ["osmesa_available", "MarkerRenderer", "CAMERA_DISTANCE_M"]

CAMERA_DISTANCE_M = 20.0
_FAR_AWAY = np.array([0.0, -1.0e4, 0.0])


def osmesa_available() -> bool:
    """True when the libOSMesa shared library can be found."""
    return ctypes.util.find_library("OSMesa") is not None


def _import_pyrender():
    if os.environ.get("PYOPENGL_PLATFORM", "osmesa") != "osmesa":
        raise BiomotionError(f"PYOPENGL_PLATFORM is {os.environ['PYOPENGL_PLATFORM']!r}; biomotion renders with osmesa")
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    if not osmesa_available():
        raise BiomotionError("libOSMesa not found: install it with `apt-get install -y libosmesa6` (or run `make setup`)")
    import pyrender
    return pyrender


def _stable_cache_class(pyrender):
    from pyrender.shader_program import ShaderProgramCache

    class _StableProgramCache(ShaderProgramCache):
        """Shader cache keyed on shader names and defines, not on the GL context object."""

        def __init__(self, shader_dir=None):
            super().__init__(shader_dir)
            self._stable = {}

        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
            prog = self._stable.get(key)
            if prog is None:
                prog = super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)
                self._stable[key] = prog
            return prog

        def clear(self):
            super().clear()
            self._stable = {}

    return _StableProgramCache


class MarkerRenderer:
    """Renders spheres (markers and distractors) as a coverage mask, frame by frame.

    Parameters
    ----------
    camera : OrthoCamera
    n_spheres : int
        Spheres in the scene (markers first, then distractors).
    radii_m : array (n_spheres,)
        Sphere radii in metres.
    msaa : bool
        Use pyrender's 4× multisampled framebuffer (anti-aliased edges).
    subdivisions : int
        Icosphere subdivisions. 2 (162 vertices, 320 faces) keeps the silhouette within ~1% of the
        radius (0.06 px at r = 6 px) and renders ~1.8× faster than 3: vertex work dominates
        llvmpipe's time here.
    """

    def __init__(self, camera: OrthoCamera, n_spheres: int, radii_m, *, msaa: bool = True, subdivisions: int = 2):
        pyrender = _import_pyrender()
        import trimesh

        self.camera = camera
        radii = np.broadcast_to(np.asarray(radii_m, dtype=float), (n_spheres,))
        if (radii <= 0).any() or not np.isfinite(radii).all():
            raise BiomotionError("sphere radius must be positive")
        self.scene = pyrender.Scene(bg_color=np.array([0.0, 0.0, 0.0, 1.0]), ambient_light=np.array([1.0, 1.0, 1.0]))
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=np.array([1.0, 1.0, 1.0, 1.0]))
        unit = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
        # One instanced mesh: a single draw call for all spheres; per-frame poses are written into
        # its instance buffer (see `_upload_poses`).
        self._poses = np.tile(np.eye(4), (n_spheres, 1, 1))
        self._poses[:, [0, 1, 2], [0, 1, 2]] = radii[:, None]
        self._poses[:, :3, 3] = _FAR_AWAY
        mesh = pyrender.Mesh.from_trimesh(unit, material=material, smooth=True, poses=self._poses.copy())
        self._prim = mesh.primitives[0]
        self.scene.add(mesh)
        self.radii = radii.copy()
        w, h = camera.width, camera.height
        cam = pyrender.OrthographicCamera(xmag=w / 2 / camera.px_per_m, ymag=h / 2 / camera.px_per_m,
                                          znear=0.05, zfar=2 * CAMERA_DISTANCE_M)
        self.cam_node = self.scene.add(cam, pose=np.eye(4))
        try:
            self.renderer = pyrender.OffscreenRenderer(w, h)
        except Exception as exc:  # pragma: no cover - depends on the system GL
            raise BiomotionError(f"cannot create an OSMesa rendering context: {exc}") from None
        rend = self.renderer._renderer
        # Fix 1: a shader cache that hits under OSMesa.
        rend._program_cache = _stable_cache_class(pyrender)()
        # Fix 2: let pyrender draw into our framebuffers under OSMesa (MSAA when asked).
        self.samples = 4 if msaa else 0
        self.renderer._platform.supports_framebuffers = lambda: True
        rend._configure_main_framebuffer = self._configure_framebuffers
        rend._delete_main_framebuffer = self._delete_framebuffers
        rend._read_main_framebuffer = self._read_coverage
        #: pixel boxes (x0, y0, x1, y1), rows top-down, end-exclusive, outside which the last
        #: rendered coverage is zero
        self.last_boxes: list[tuple[int, int, int, int]] = []
        # FLAT: the colour is the base colour (no lighting); back faces culled (the sphere's
        # front faces alone cover its silhouette).
        self.flags = pyrender.RenderFlags.FLAT
        r, u, d = camera.basis()
        self._rot = np.stack([r, u, -d], axis=1)

    def _configure_framebuffers(self) -> None:
        """pyrender's framebuffer hook: an R8 (+ depth) multisampled target and an R8 resolve target."""
        from OpenGL import GL

        rend = self.renderer._renderer
        if rend._main_fb is not None:
            return
        w, h = self.camera.width, self.camera.height
        colour, colour_ms, depth_ms = (int(b) for b in GL.glGenRenderbuffers(3))
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, colour)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_R8, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, colour_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, self.samples, GL.GL_R8, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, self.samples, GL.GL_DEPTH_COMPONENT24, w, h)
        fb, fb_ms = (int(b) for b in GL.glGenFramebuffers(2))
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, fb)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, colour)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, fb_ms)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, colour_ms)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth_ms)
        if GL.glCheckFramebufferStatus(GL.GL_DRAW_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:  # pragma: no cover
            raise BiomotionError("the OSMesa driver cannot make an R8 multisampled framebuffer")
        rend._main_fb, rend._main_fb_ms = fb, fb_ms
        rend._main_cb, rend._main_cb_ms, rend._main_db, rend._main_db_ms = colour, colour_ms, None, depth_ms
        rend._main_fb_dims = (w, h)

    def _delete_framebuffers(self) -> None:
        from OpenGL import GL

        rend = self.renderer._renderer
        if rend._main_fb is not None:
            GL.glDeleteFramebuffers(2, [rend._main_fb, rend._main_fb_ms])
            GL.glDeleteRenderbuffers(3, [rend._main_cb, rend._main_cb_ms, rend._main_db_ms])
        rend._main_fb = rend._main_fb_ms = rend._main_cb = rend._main_cb_ms = rend._main_db_ms = None

    def _sphere_boxes(self, centres_m: np.ndarray, view_centre_m: np.ndarray, ok: np.ndarray) -> list:
        """Pixel boxes (x0, y0, x1, y1), rows top-down, end-exclusive, that hold each drawn
        sphere's image."""
        cam = self.camera
        xy, _ = cam.project_points(centres_m[ok][None], view_centre_m[None])
        x, y = xy[0, :, 0], xy[0, :, 1]
        reach = self.radii[ok] * cam.px_per_m + 2.0             # silhouette plus an edge pixel
        x0 = np.clip(np.floor(x - reach), 0, cam.width).astype(int)
        x1 = np.clip(np.ceil(x + reach), 0, cam.width).astype(int)
        y0 = np.clip(np.floor(y - reach), 0, cam.height).astype(int)
        y1 = np.clip(np.ceil(y + reach), 0, cam.height).astype(int)
        keep = (x1 > x0) & (y1 > y0)
        return list(zip(x0[keep].tolist(), y0[keep].tolist(), x1[keep].tolist(), y1[keep].tolist()))

    def _read_coverage(self, scene, flags):
        """Resolve the sphere boxes of the MSAA framebuffer and read the red channel: (H, W) uint8."""
        from OpenGL import GL

        rend = self.renderer._renderer
        w, h = rend._main_fb_dims
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, rend._main_fb)
        GL.glClearColor(0.0, 0.0, 0.0, 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, rend._main_fb_ms)
        for x0, top, x1, bottom in self.last_boxes:  # GL counts rows bottom-up
            y0, y1 = h - bottom, h - top
            GL.glBlitFramebuffer(x0, y0, x1, y1, x0, y0, x1, y1, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, rend._main_fb)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        buf = GL.glReadPixels(0, 0, w, h, GL.GL_RED, GL.GL_UNSIGNED_BYTE)
        return np.frombuffer(buf, dtype=np.uint8).reshape(h, w)[::-1], None

    def _upload_poses(self) -> None:
        """Write the instance poses into the primitive's model-matrix buffer (once it exists)."""
        prim = self._prim
        prim._poses = self._poses  # keep pyrender's own view (bounds) in step
        if not prim._in_context():
            return  # uploaded with these poses by the first draw
        from OpenGL import GL

        data = np.ascontiguousarray(np.transpose(self._poses, [0, 2, 1]).astype(np.float32).ravel())
        # pyrender's buffers for a primitive: [vertex attributes, model matrices, (elements)]
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[1])
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)

    @property
    def program_count(self) -> int:
        """Shader programs compiled so far (stays tiny when the cache works)."""
        return len(self.renderer._renderer._program_cache._program_cache)

    def render(self, centres_m: np.ndarray, view_centre_m: np.ndarray, shown: np.ndarray) -> np.ndarray:
        """Render one frame.

        Parameters
        ----------
        centres_m : (n_spheres, 3) sphere centres, metres (NaN rows are not drawn)
        view_centre_m : (3,) the camera's view centre C for this frame
        shown : (n_spheres,) bool, which spheres to draw

        Returns
        -------
        coverage : (H, W) uint8, 255 where a sphere covers the pixel fully (anti-aliased edges)
        """
        ok = np.asarray(shown, bool) & np.isfinite(centres_m).all(axis=1)
        self._poses[:, :3, 3] = np.where(ok[:, None], centres_m, _FAR_AWAY)
        self._upload_poses()
        self.last_boxes = self._sphere_boxes(centres_m, view_centre_m, ok)
        cam_pose = np.eye(4)
        cam_pose[:3, :3] = self._rot
        _, _, d = self.camera.basis()
        cam_pose[:3, 3] = view_centre_m - CAMERA_DISTANCE_M * d
        self.scene.set_pose(self.cam_node, cam_pose)
        coverage, _ = self.renderer.render(self.scene, flags=self.flags)
        return np.ascontiguousarray(coverage)

    def close(self) -> None:
        if getattr(self, "renderer", None) is not None:
            self.renderer.delete()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
