"""The fast renderer: ray cast each camera, defocus by layers, expose on the sensor."""

from __future__ import annotations

import itertools
import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, did_you_mean
from focusnav.rig import Rig
from focusnav.sim.primitives import Scene
from focusnav.sim.render import _defocus, _malloc, _raycast
from focusnav.sim.render._camera import Camera, PackedScene, cameras, pack_scene
from focusnav.sim.sensor import SensorModel
from focusnav.sim.textures import atlas

__all__ = ["RenderResult", "Renderer", "default_threads"]

_DEFOCUS = {"fast": _defocus.defocus, "reference_layered": _defocus.defocus_reference_layered}
_BACKENDS = ("auto", "c", "numpy")

#: Largest blur-circle diameter (px) the defocus renders. A surface nearer than the
#: distance where the blur reaches this is blurred as if at that distance (its depth
#: output stays true). The cost of the layered defocus grows with the square of the blur
#: (one layer per ``step_px`` of blur, each filtered with a kernel that wide), so a person
#: a few cm in front of a lens (blur of hundreds of px) took minutes per frame; a blur this
#: wide already spreads a surface's texture to its mean across a third of the image.
MAX_BLUR_PX = 48.0

#: Largest image side (px) the renderer draws. ``focusnav render`` peaked at ~0.9 GB
#: resident at 2560x1920 (~0.44 GB at 640x480), so 4096x4096 takes a few GB; a typo
#: such as ``rig.width_px=100000`` is refused, not run for hours.
MAX_IMAGE_SIDE_PX = 4096

_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _pool(n: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``n`` threads (created once, reused by every renderer)."""
    with _POOLS_LOCK:
        pool = _POOLS.get(n)
        if pool is None:
            pool = _POOLS[n] = ThreadPoolExecutor(n, thread_name_prefix="focusnav-render")
        return pool


def default_threads(n_cameras: int) -> int:
    """Threads a renderer uses by default: one per camera, at most one per usable core.

    ``FOCUSNAV_RENDER_THREADS`` sets it (up to one per camera, even past the cores); else
    ``OMP_NUM_THREADS`` (Dask sets it to 1 in each worker process, so a sweep's workers do
    not oversubscribe the cores) caps it further.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    limit = {"FOCUSNAV_RENDER_THREADS": n_cameras, "OMP_NUM_THREADS": min(cores, n_cameras)}
    for var, most in limit.items():
        raw = os.environ.get(var, "").strip()
        if raw:
            try:
                v = int(raw)
            except ValueError:
                raise ConfigError(f"{var}: expected a positive integer, got {raw!r}") from None
            if v < 1:
                raise ConfigError(f"{var}: expected a positive integer, got {raw!r}")
            return max(1, min(v, most))
    return max(1, min(cores, n_cameras))


@dataclass(frozen=True)
class RenderResult:
    """One synchronised frame of every camera, nearest focus first.

    Attributes
    ----------
    images : (n, H, W) ndarray of uint8
        What the cameras deliver (defocused, noisy, quantised). Row 0 is the top.
    depth : (n, H, W) ndarray of float32, m
        Axial depth of each pixel before defocus (``inf`` for sky).
    radiance : (n, H, W) ndarray of float32
        All-in-focus scene radiance (unit light and a 0.5 albedo give ~0.5).
    blurred : (n, H, W) ndarray of float32
        Defocused radiance, before the sensor model.

    ``depth``, ``radiance`` and ``blurred`` are read-only: a renderer that reuses a static
    view (see :class:`Renderer`'s ``reuse_static``) hands the same arrays out again.
    """

    images: NDArray[np.uint8]
    depth: NDArray[np.float32]
    radiance: NDArray[np.float32]
    blurred: NDArray[np.float32]


def _check_pose(pose: Any) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise ConfigError(f"pose: expected (x, y, yaw) numbers, got {pose!r}") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ConfigError(f"pose: expected finite (x, y, yaw), got {pose!r}")
    return x, y, yaw


class Renderer:
    """Renders a rig's synchronised, defocused, noisy camera images of a scene.

    Each camera ray-casts the scene from its own pose (the rig's small vergence and focus
    breathing included), giving all-in-focus radiance and axial depth; the layered
    thin-lens defocus of DESIGN §5 blurs it; the :class:`~focusnav.sim.sensor.SensorModel`
    turns it into 8-bit images.

    Parameters
    ----------
    rig : focusnav.Rig
    sensor : SensorModel
    step_px : float, px, default 0.5
        Largest blur difference between adjacent depth layers. DESIGN §5 asks for at most
        ~1 px; at 1 px, mixing two discs near focus makes a floor ~4 % sharper than the
        reference renderer (sharpness is convex in the blur), at 0.5 px ~1 %.
    base_sigma_px : float, px, default 0.5
        Gaussian for lens, pixel and analog bandwidth, applied after defocus.
    fill : bool, default True
        Disocclusion fill of hidden background before blurring.
    fill_occlusion : {"summed", "over"}, default "summed"
        How the nearer layers hide the fill's hidden surface. ``"summed"`` hides it where
        their blurred coverages, added up, cover the pixel (tested against the thin-lens
        reference). ``"over"`` (the default before 2026-12-21, which the README's older
        tables were made with; ``--set render.fill_occlusion=over`` brings it back) lets
        it show through a near surface that spans many layers (slanted, within ~0.3 m of a
        lens), so posts and floor behind a table top the robot is under show sharp.
        See :func:`focusnav.sim.render._defocus.defocus`.
    margin_px : int, default 12
        Extra pixels ray-cast around the frame so that blur near the image border pulls
        in real scene content; beyond the margin the image is mirrored.
    defocus : {"fast", "reference_layered"}
        ``"reference_layered"`` filters every layer over the whole frame (the
        straightforward version, the benchmark's reference); same result, slower.
    backend : {"auto", "c", "numpy"}
        Ray casting and texturing in the C kernel (``"auto"`` uses it when built) or NumPy.
    threads : int, optional
        Threads a frame is rendered on (the C kernels and OpenCV release the GIL): with the
        C backend each camera's ray cast is split into one band of rows per thread, then
        the cameras are defocused and exposed each on its own thread. Default
        :func:`default_threads`: one per camera up to the usable cores. The images do not
        depend on it.
    reuse_static : bool, default True
        When nothing the defocused field depends on has changed since the previous frame
        (the rig's pose and floor height, the focus distances, and every primitive that can
        appear in a camera's view, incl. its margin), reuse that frame's field and draw
        only the sensor noise anew, as a robot standing still in a still scene sees the
        same picture with new noise. The images are the ones rendering afresh would give,
        bit for bit (tests); it only saves the time. Benchmarks turn it off.

    Notes
    -----
    The first renderer of a process sets glibc's malloc to keep freed memory for reuse
    (up to 256 MB at the heap's top; ``FOCUSNAV_MALLOC_TUNING=0`` opts out): a frame's
    hundreds of large temporaries then no longer fault their pages in anew, which took an
    eighth of a frame rendered on the main thread. See ``focusnav.sim.render._malloc``.
    """

    def __init__(
        self,
        rig: Rig,
        *,
        sensor: SensorModel | None = None,
        step_px: float = 0.5,
        base_sigma_px: float = 0.5,
        fill: bool = True,
        fill_occlusion: str = "summed",
        margin_px: int = 12,
        defocus: str = "fast",
        backend: str = "auto",
        threads: int | None = None,
        reuse_static: bool = True,
    ) -> None:
        if not isinstance(rig, Rig):
            raise ConfigError(f"rig: expected a focusnav.Rig, got {type(rig).__name__}")
        for name in ("width_px", "height_px"):
            if getattr(rig, name) > MAX_IMAGE_SIDE_PX:
                raise ConfigError(
                    f"rig.{name}: the renderer draws images of at most {MAX_IMAGE_SIDE_PX} px "
                    f"on a side, got {getattr(rig, name)}"
                )
        sensor = SensorModel() if sensor is None else sensor
        if not isinstance(sensor, SensorModel):
            raise ConfigError(f"sensor: expected a SensorModel, got {type(sensor).__name__}")
        if not (math.isfinite(step_px) and step_px > 0):
            raise ConfigError(f"step_px: expected a positive number, got {step_px!r}")
        if not (math.isfinite(base_sigma_px) and base_sigma_px >= 0):
            raise ConfigError(f"base_sigma_px: expected a number >= 0, got {base_sigma_px!r}")
        if not isinstance(margin_px, int) or margin_px < 0:
            raise ConfigError(f"margin_px: expected an integer >= 0, got {margin_px!r}")
        if defocus not in _DEFOCUS:
            raise ConfigError(
                f"defocus: expected one of {sorted(_DEFOCUS)}, got {defocus!r}"
                f"{did_you_mean(str(defocus), _DEFOCUS)}"
            )
        if fill_occlusion not in _defocus.FILL_OCCLUSIONS:
            raise ConfigError(
                f"fill_occlusion: expected one of {list(_defocus.FILL_OCCLUSIONS)}, got "
                f"{fill_occlusion!r}{did_you_mean(str(fill_occlusion), _defocus.FILL_OCCLUSIONS)}"
            )
        if backend not in _BACKENDS:
            raise ConfigError(
                f"backend: expected one of {list(_BACKENDS)}, got {backend!r}"
                f"{did_you_mean(str(backend), _BACKENDS)}"
            )
        if threads is None:
            threads = default_threads(rig.n_cameras)
        elif isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ConfigError(f"threads: expected a positive integer, got {threads!r}")
        from focusnav.sim.render import _fast

        if backend == "c" and not _fast.available():
            raise ConfigError(
                "backend='c': the C kernel focusnav.sim.render._ckernel is not built; run "
                "`python setup.py build_ext --inplace` (or reinstall focusnav)"
            )
        self.rig = rig
        self.sensor = sensor
        self.step_px = float(step_px)
        self.base_sigma_px = float(base_sigma_px)
        self.fill = bool(fill)
        self.fill_occlusion = fill_occlusion
        self.margin_px = margin_px
        self.defocus = defocus
        self.threads = min(threads, rig.n_cameras)
        self.backend = "c" if backend == "auto" and _fast.available() else backend
        if self.backend == "auto":
            self.backend = "numpy"
        self.reuse_static = bool(reuse_static)
        self._last: tuple[tuple[Any, ...], tuple[Any, Any, Any]] | None = None
        _malloc.keep_freed_memory()  # a frame's temporaries reused, not faulted in anew

    # ------------------------------------------------------------------ helpers
    def _focus(self, focus_m: Sequence[float] | None) -> tuple[float, ...]:
        n = self.rig.n_cameras
        if focus_m is None:
            return self.rig.focus_m
        try:
            fs = tuple(float(s) for s in focus_m)
        except (TypeError, ValueError):
            raise ConfigError(
                f"focus_m: expected {n} focus distances (m), got {focus_m!r}"
            ) from None
        if len(fs) != n or not all(math.isfinite(s) and s > self.rig.focal_length_m for s in fs):
            raise ConfigError(
                f"focus_m: expected {n} finite focus distances beyond the focal length "
                f"({self.rig.focal_length_m} m), got {focus_m!r}"
            )
        return fs

    def optics(self, camera: int, focus_m: float | None = None) -> _defocus.DefocusOptics:
        """Blur-versus-dioptre of ``camera`` (optionally refocused to ``focus_m``)."""
        r = self.rig
        return _defocus.DefocusOptics.thin_lens(
            focal_length_m=r.focal_length_m,
            f_number=r.f_number,
            focus_m=r.focus_m[camera] if focus_m is None else focus_m,
            pixel_pitch_m=r.pixel_pitch_m,
        )

    def _cameras(
        self, pose: tuple[float, float, float], base_z: float, focus: tuple[float, ...]
    ) -> list[Camera]:
        cams = cameras(self.rig, pose, base_z=base_z)
        out = []
        for i, cam in enumerate(cams):
            # focus breathing follows the (possibly overridden) focus distance
            f = self.rig.focal_length_m
            fp = f * focus[i] / (focus[i] - f) / self.rig.pixel_pitch_m
            out.append(
                Camera(
                    cam.centre,
                    cam.forward,
                    cam.right,
                    cam.down,
                    fp,
                    cam.cx,
                    cam.cy,
                    cam.width,
                    cam.height,
                )
            )
        return out

    def _margin_cameras(
        self, pose: tuple[float, float, float], base_z: float, focus: tuple[float, ...]
    ) -> list[Camera]:
        """The cameras at ``pose``, each grown by the margin the defocus reads from."""
        return [c.with_margin(self.margin_px) for c in self._cameras(pose, base_z, focus)]

    def _static_key(
        self,
        packed: PackedScene,
        cams: list[Camera],
        pose: tuple[float, float, float],
        base_z: float,
        focus: tuple[float, ...],
    ) -> tuple[Any, ...]:
        """Everything the defocused field of a frame depends on (see ``reuse_static``).

        The casters test a primitive only inside its screen box in a camera (with the
        margin), so a primitive whose box is empty in every camera changes nothing; the
        others enter in their order (it settles equal-depth ties).
        """
        seen = np.zeros(packed.n_prims, dtype=np.bool_)
        for cam in cams:
            b = _raycast.screen_boxes(cam, packed)
            seen |= (b[:, 0] < b[:, 1]) & (b[:, 2] < b[:, 3])
        nb = packed.n_boxes
        config = (
            self.rig,
            self.step_px,
            self.base_sigma_px,
            self.fill,
            self.fill_occlusion,
            self.margin_px,
        )
        return (
            config,
            (self.defocus, self.backend, MAX_BLUR_PX, _defocus.PYRAMID_MIN_BLUR_PX),
            pose,
            base_z,
            focus,
            packed.sky,
            packed.boxes[seen[:nb]].tobytes(),
            packed.cyls[seen[nb:]].tobytes(),
            packed.prim_tex[seen].tobytes(),
            packed.prim_mat[seen].tobytes(),
        )

    def cast(
        self, cam: Camera, packed: PackedScene
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int32]]:
        """All-in-focus radiance, axial depth and primitive index ``(H, W)`` of one camera."""
        if self.backend == "c":
            from focusnav.sim.render import _fast

            return _fast.cast_and_shade(cam, packed)
        t, prim, face = _raycast.cast_pinhole(cam, packed)
        rows, cols = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
        dirs = cam.directions(rows, cols).reshape(-1, 3)
        rad = _raycast.radiance_at(
            cam.centre,
            dirs,
            t.ravel(),
            prim.ravel(),
            face.ravel(),
            packed,
            cam.right / cam.focal_px,
            cam.down / cam.focal_px,
        )
        return rad.reshape(t.shape).astype(np.float32), t.astype(np.float32), prim

    def cast_hidden(
        self, cam: Camera, packed: PackedScene, prim: NDArray[np.int32], mask: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Radiance and dioptre of the surface behind the visible one at ``mask`` (else NaN)."""
        if self.backend == "c":
            from focusnav.sim.render import _fast

            return _fast.cast_hidden(cam, packed, prim, mask)  # the same values, fewer passes
        rad2, dep2 = _raycast.cast_hidden(cam, packed, prim, mask)
        with np.errstate(divide="ignore", invalid="ignore"):
            dio2 = np.where(np.isinf(dep2), 0.0, 1.0 / dep2)
        return rad2.astype(np.float32), dio2

    def _field(
        self,
        packed: PackedScene,
        cams: list[Camera],
        focus: tuple[float, ...],
        expose: Callable[[int, NDArray[np.float32]], None] | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
        """Radiance, depth and defocused radiance ``(n, H, W)`` of every camera.

        ``cams`` are :meth:`_margin_cameras` at the frame's pose.

        ``expose(i, blurred_i)``, if given, is called on camera ``i``'s thread as soon as
        its defocused image is done.
        """
        m = self.margin_px
        n, h, w = self.rig.n_cameras, self.rig.height_px, self.rig.width_px
        rad = np.empty((n, h, w), dtype=np.float32)
        dep = np.empty((n, h, w), dtype=np.float32)
        blur = np.empty((n, h, w), dtype=np.float32)
        fn = _DEFOCUS[self.defocus]
        threaded = self.threads > 1 and n > 1
        if threaded:
            atlas()  # built once, before the threads (else each would build its own)
        casts: list[Any] = [None] * n
        if threaded and self.backend == "c":
            # Every camera's cast in one band of rows per thread, all before any defocus:
            # three cameras on two threads would otherwise leave a thread idle for a whole
            # camera. A row is cast on its own, so the bands give the whole frame's values.
            from focusnav.sim.render import _fast

            casts = [
                (
                    np.empty((c.height, c.width), dtype=np.float32),
                    np.empty((c.height, c.width), dtype=np.float32),
                    np.empty((c.height, c.width), dtype=np.int32),
                )
                for c in cams
            ]
            futs = []
            for i, c in enumerate(cams):
                edges = np.linspace(0, c.height, self.threads + 1).round().astype(int)
                for r0, r1 in itertools.pairwise(edges):
                    rows = (int(r0), int(r1))
                    futs.append(
                        _pool(self.threads).submit(_fast.cast_rows, c, packed, casts[i], rows)
                    )
            for fut in futs:
                fut.result()

        def one(i: int) -> None:
            # every camera's arrays are its own: the threads share only read-only inputs
            cam_m = cams[i]
            r_i, d_i, p_i = casts[i] if casts[i] is not None else self.cast(cam_m, packed)
            dio = np.divide(1.0, d_i, dtype=np.float64)  # 1 / depth, 0 for the sky
            dio[np.isinf(d_i)] = 0.0
            optics = self.optics(i, focus[i])
            # nearer than the MAX_BLUR_PX distance: blurred as at that distance
            dio_cap = optics.focus_dioptre + MAX_BLUR_PX / optics.slope_px
            np.minimum(dio, dio_cap, out=dio)
            hidden = None
            if self.fill:
                mask = _defocus.hidden_candidates(dio, optics, step_px=self.step_px)
                if mask.any():
                    rad2, dio2 = self.cast_hidden(cam_m, packed, p_i, mask)
                    hidden = (rad2, np.minimum(dio2, dio_cap))
            b_i = fn(
                r_i,
                dio,
                optics,
                step_px=self.step_px,
                base_sigma_px=self.base_sigma_px,
                fill=self.fill,
                hidden=hidden,
                fill_occlusion=self.fill_occlusion,
            )
            sl = (slice(m, m + h), slice(m, m + w))
            rad[i], dep[i], blur[i] = r_i[sl], d_i[sl], b_i[sl]
            if expose is not None:
                expose(i, blur[i])

        if threaded:
            for fut in [_pool(self.threads).submit(one, i) for i in range(n)]:
                fut.result()
        else:
            for i in range(n):
                one(i)
        return rad, dep, blur

    # ------------------------------------------------------------------- public
    def render(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
        gains: Sequence[float] | None = None,
        focus_m: Sequence[float] | None = None,
        velocity: tuple[float, float] | None = None,
    ) -> RenderResult:
        """Render one synchronised frame of every camera.

        Parameters
        ----------
        scene : Scene
        pose : (x, y, yaw)
            Robot pose in the world (m, m, rad).
        rng : numpy.random.Generator
            Sensor noise source (the only randomness).
        base_z : float, m
            Height of the floor the robot stands on.
        gains : sequence of float, optional
            Per-camera gains for this frame (replacing the sensor's), e.g. gain drift.
        focus_m : sequence of float, optional
            Per-camera focus distances for this frame (replacing the rig's), e.g. focus
            drift; the blur and the focus breathing follow them.
        velocity : (v, omega), optional
            Robot velocity (m/s, rad/s) for interlace and motion blur; ignored when
            neither is enabled in the sensor.

        Returns
        -------
        RenderResult
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        p = _check_pose(pose)
        if not math.isfinite(float(base_z)):
            raise ConfigError(f"base_z: expected a finite number, got {base_z!r}")
        focus = self._focus(focus_m)
        self.sensor.camera_gains(self.rig.n_cameras, gains)  # validate before the work
        v, om = (0.0, 0.0)
        if velocity is not None:
            try:
                v, om = (float(a) for a in velocity)
            except (TypeError, ValueError):
                raise ConfigError(f"velocity: expected (v, omega), got {velocity!r}") from None
            if not (math.isfinite(v) and math.isfinite(om)):
                raise ConfigError(f"velocity: expected finite (v, omega), got {velocity!r}")
        packed = pack_scene(scene)
        bz = float(base_z)
        sensor = self.sensor
        moving = velocity is not None and (v != 0.0 or om != 0.0)

        def at(dt: float) -> tuple[float, float, float]:
            x, y, yaw = p
            if abs(om) < 1e-12:
                return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
            r = v / om
            y2 = yaw + om * dt
            return (
                x + r * (math.sin(y2) - math.sin(yaw)),
                y - r * (math.cos(y2) - math.cos(yaw)),
                y2,
            )

        def exposure(
            t0: float,
        ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
            if sensor.exposure_s <= 0 or not moving or sensor.motion_samples == 1:
                return self._field(packed, self._margin_cameras(at(t0), bz, focus), focus)
            k = sensor.motion_samples
            acc = None
            first = None
            for j in range(k):
                pose_j = at(t0 + sensor.exposure_s * (j + 0.5) / k)
                res = self._field(packed, self._margin_cameras(pose_j, bz, focus), focus)
                first = res if first is None else first
                acc = res[2].copy() if acc is None else acc + res[2]
            assert first is not None and acc is not None
            return first[0], first[1], acc / np.float32(k)

        one_field = not (sensor.interlace and moving) and (
            sensor.exposure_s <= 0 or not moving or sensor.motion_samples == 1
        )
        if one_field:
            # each camera exposed on its own thread as soon as it is blurred; the noise is
            # drawn here first, in camera order, as SensorModel.expose draws it
            n, h, w = self.rig.n_cameras, self.rig.height_px, self.rig.width_px
            g = sensor.camera_gains(n, gains)
            sensor.vignette(h, w)  # cached before the threads
            noise = [sensor.noise(rng, h, w) for _ in range(n)]
            images = np.empty((n, h, w), dtype=np.uint8)

            def expose(i: int, blurred: NDArray[np.float32]) -> None:
                images[i] = sensor.expose_camera(blurred, float(g[i]), noise[i])

            p0 = at(0.0)
            cams = self._margin_cameras(p0, bz, focus)
            key = self._static_key(packed, cams, p0, bz, focus) if self.reuse_static else None
            last = self._last
            if key is not None and last is not None and last[0] == key:
                rad, dep, blur = last[1]
                for i in range(n):
                    expose(i, blur[i])
            else:
                rad, dep, blur = self._field(packed, cams, focus, expose)
                for arr in (rad, dep, blur):
                    arr.flags.writeable = False
                self._last = None if key is None else (key, (rad, dep, blur))
            return RenderResult(images=images, depth=dep, radiance=rad, blurred=blur)
        rad, dep, blur = exposure(0.0)
        if sensor.interlace and moving:
            blur = blur.copy()
            blur[:, 1::2] = exposure(sensor.field_interval_s)[2][:, 1::2]
        images = sensor.expose(blur, rng=rng, gains=gains)
        for arr in (rad, dep, blur):
            arr.flags.writeable = False
        return RenderResult(images=images, depth=dep, radiance=rad, blurred=blur)
