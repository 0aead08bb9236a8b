"""Cheap synthetic focal stacks for the safety tests: a textured pattern blurred per cell so
that a chosen label map is what ``depth_map`` reads, plus fresh sensor noise every frame."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from focusnav import Rig

#: The paper's bare floor, top to bottom: far, far, far, medium, medium.
FLOOR = np.array([[0] * 8] * 3 + [[1] * 8] * 2, dtype=np.int8)

SMALL_RIG = Rig(width_px=160, height_px=120)


class SynthStack:
    """Stacks of ``n`` frames (H, W) whose sharpest camera per cell follows ``labels``.

    Camera ``i`` of a cell whose label is ``L`` (sharpest camera ``k = n - 1 - L``) is
    blurred with a Gaussian of sigma ``sigma_step * |i - k|`` (plus a tiny base blur), so the
    label is unambiguous; a negative label gives a textureless (flat) cell. ``frame(rng)``
    adds fresh read noise (sigma ``noise`` DN) and quantises.
    """

    def __init__(
        self,
        labels: NDArray[np.integer] = FLOOR,
        *,
        shape: tuple[int, int] = (120, 160),
        n: int = 3,
        sigma_step: float = 1.6,
        noise: float = 0.8,
        seed: int = 0,
        mean: float = 128.0,
        contrast: float = 60.0,
    ) -> None:
        self.labels = np.asarray(labels)
        self.shape, self.n, self.noise, self.mean = shape, n, noise, mean
        rng = np.random.default_rng(seed)
        base = mean + contrast * rng.standard_normal(shape)
        base = cv2.GaussianBlur(base, (0, 0), 0.6)
        self._levels = [
            base if d == 0 else cv2.GaussianBlur(base, (0, 0), sigma_step * d) for d in range(n)
        ]
        self.clean = self._compose()

    def _compose(self) -> NDArray[np.float64]:
        rows, cols = self.labels.shape
        h, w = self.shape
        out = np.empty((self.n, h, w))
        for r in range(rows):
            for c in range(cols):
                sl = (
                    slice(r * h // rows, (r + 1) * h // rows),
                    slice(c * w // cols, (c + 1) * w // cols),
                )
                lab = int(self.labels[r, c])
                if lab < 0:  # textureless: only sensor noise, perception says UNKNOWN
                    out[:, sl[0], sl[1]] = self.mean
                    continue
                k = self.n - 1 - lab
                for i in range(self.n):
                    out[i][sl] = self._levels[abs(i - k)][sl]
        return out

    def frame(
        self, rng: np.random.Generator, *, gain: float = 1.0, dtype: type = np.uint8
    ) -> NDArray:
        """One noisy stack, quantised to ``dtype`` (floats stay on the 0-255 scale)."""
        img = self.clean * gain + rng.normal(0.0, self.noise, self.clean.shape)
        img = np.clip(np.rint(img), 0, 255)
        if dtype == np.uint16:
            return (img * 257).astype(np.uint16)
        return img.astype(dtype)


def defocused(stack: SynthStack, focus_m, nominal=(0.4, 1.0, 2.0)) -> NDArray[np.float64]:
    """The clean stack with extra blur on cameras whose focus drifted (an emulation of the
    renderer's ``focus_m`` override: sigma 4 px per dioptre of drift)."""
    out = stack.clean.copy()
    for i, (f, f0) in enumerate(zip(focus_m, nominal, strict=True)):
        sigma = 4.0 * abs(1.0 / f - 1.0 / f0)
        if sigma > 0.05:
            out[i] = cv2.GaussianBlur(out[i], (0, 0), sigma)
    return out


def closed_loop(
    specs,
    *,
    steps: int,
    seed: int = 0,
    source: SynthStack | None = None,
    pipeline=None,
    on_step=None,
):
    """Run ``steps`` cycles at 4 Hz of synthetic frames -> faults -> Pipeline.

    Returns ``(injector, pipeline)``. The injector's overrides are honoured: ``gains``
    multiply the cameras, ``focus_m`` blurs the drifted ones (see :func:`defocused`).
    """
    from focusnav.runtime import Pipeline
    from focusnav.sim.faults import FaultInjector

    ss = np.random.SeedSequence(seed)
    rng_frames, rng_faults = (np.random.default_rng(s) for s in ss.spawn(2))
    src = source if source is not None else SynthStack(FLOOR)
    inj = FaultInjector(specs, n_cameras=src.n, rng=rng_faults, focus_m=(0.4, 1.0, 2.0))
    pipe = pipeline if pipeline is not None else Pipeline(rig=SMALL_RIG)
    for k in range(steps):
        t = k * 0.25
        ov = inj.render_overrides(t)
        clean = defocused(src, ov["focus_m"]) if "focus_m" in ov else src.clean
        gains = np.asarray(ov.get("gains", [1.0] * src.n))[:, None, None]
        img = clean * gains + rng_frames.normal(0.0, src.noise, clean.shape)
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        frame, stamps = inj.apply(t, img)
        res = pipe.step(t, frame, stamps=stamps)
        inj.observe(res)
        if on_step is not None:
            on_step(k, res)
    return inj, pipe
