"""Scene-level checks: in-focus exactness, crossover, layer stability, reference agreement,
and texture anti-aliasing (DESIGN §5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _render_helpers import carpet_floor, region_sad

from focusnav import Rig
from focusnav.sim.primitives import Box, Material, Scene
from focusnav.sim.render import Renderer
from focusnav.sim.render._reference import reference_render

# cameras on one spot looking straight ahead: a wall box facing them is at one depth
FRONTAL = Rig(pitch_deg=0.0, convergence_m=float("inf"), spacing_m=0.0)


def _wall(axial_m: float, texture: str = "carpet") -> Scene:
    x_face = FRONTAL.forward_m + axial_m
    return Scene(
        (Box(x=x_face + 0.05, y=0, lx=0.1, ly=20, z0=-10, z1=10, material=Material(texture)),)
    )


def _sad(a: np.ndarray) -> float:
    a = a.astype(np.float64)
    return float(np.abs(np.diff(a, axis=1)).sum() + np.abs(np.diff(a, axis=0)).sum())


def test_in_focus_plane_through_the_renderer_is_exact() -> None:
    """A wall at camera 1's focus distance: its image is the radiance, base blur only."""
    r = Renderer(FRONTAL.with_updates(width_px=96, height_px=72), margin_px=0)
    res = r.render(_wall(FRONTAL.focus_m[1]), (0, 0, 0), rng=np.random.default_rng(0))
    assert np.ptp(res.depth[1]) < 1e-6
    want = cv2.GaussianBlur(res.radiance[1], (0, 0), 0.5, borderType=cv2.BORDER_REFLECT_101)
    np.testing.assert_array_equal(res.blurred[1], want)
    # the other cameras are blurred
    assert _sad(res.blurred[0]) < 0.95 * _sad(want)
    assert _sad(res.blurred[2]) < _sad(want)


def test_textured_plane_at_the_crossover_is_equally_sharp_in_medium_and_far(labels) -> None:
    cross = FRONTAL.crossovers_m()[1]
    assert cross == pytest.approx(1.332, abs=0.001)
    res = Renderer(FRONTAL).render(_wall(cross), (0, 0, 0), rng=np.random.default_rng(0))
    np.testing.assert_allclose(FRONTAL.blur_px(cross, 1), FRONTAL.blur_px(cross, 2), rtol=1e-9)
    s = np.stack([region_sad(im) for im in res.images]).sum(axis=(1, 2))
    assert s[1] / s[2] == pytest.approx(1.0, abs=0.01)
    assert s[0] < 0.8 * s[1]  # the near camera is far from equal


def test_sharpness_and_labels_stable_when_layers_double(labels) -> None:
    rig = Rig()
    default = Renderer(rig)
    fine = Renderer(rig, step_px=default.step_px / 2)
    coarse = default.render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(4))
    fine = fine.render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(labels(coarse.images), labels(fine.images))
    sa = np.stack([region_sad(im) for im in coarse.images])
    sb = np.stack([region_sad(im) for im in fine.images])
    assert np.max(np.abs(sa / sb - 1.0)) < 0.02


def _occlusion_scene() -> Scene:
    floor = Box(x=0, y=0, lx=40, ly=40, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet"))
    obst = Box(x=0.75, y=0.25, lx=0.1, ly=0.3, z0=0.0, z1=0.5, material=Material("wall_rich"))
    return Scene((floor, obst))


@pytest.mark.parametrize("occlusion", ["over", "summed"])
@pytest.mark.parametrize("camera", [0, 1, 2])
def test_fast_renderer_matches_the_reference_at_occlusion_edges(
    camera: int, occlusion: str
) -> None:
    """A near box's vertical outline over the floor, in each camera (foreground more, less
    and as blurred as the background): RMS on [0, 1] radiance and crop sharpness."""
    rig = Rig()
    scene = _occlusion_scene()
    res = Renderer(rig, fill_occlusion=occlusion).render(
        scene, (0, 0, 0), rng=np.random.default_rng(0)
    )
    row = 170
    edge = int(np.flatnonzero(res.depth[camera, row] < 0.9).max())
    rows, cols = (row - 16, row + 16), (edge - 24, edge + 24)
    ref = reference_render(rig, scene, (0, 0, 0), camera=camera, rows=rows, cols=cols, samples=256)
    fast = res.blurred[camera, rows[0] : rows[1], cols[0] : cols[1]]
    rms = float(np.sqrt(np.mean((fast - ref) ** 2)))
    assert rms < 0.010
    assert _sad(fast) / _sad(ref) == pytest.approx(1.0, abs=0.03)


def _slanted_wall_scene() -> Scene:
    """A brick wall turned 50 degrees, 0.13-0.8 m from the lenses (most of the frame), with
    posts and a carpet behind it: the view of a table top or a wall the robot is touching."""
    floor = Box(x=0, y=0, lx=40, ly=40, z0=-0.1, z1=0.0, kind="floor", material=Material("carpet"))
    wall = Box(x=0.35, y=0.0, lx=0.02, ly=1.6, yaw=np.radians(50.0), z0=0.0, z1=1.2,
               material=Material("wall_rich"))  # fmt: skip
    posts = tuple(
        Box(x=0.6, y=y, lx=0.04, ly=0.04, z0=0.0, z1=1.0, material=Material("wall_rich"))
        for y in (-0.3, -0.1, 0.1, 0.3)
    )
    return Scene((floor, wall, *posts))


def _inside_the_wall(fill: bool, occlusion: str | None = None) -> list[tuple[float, float]]:
    """(RMS error, sharpness ratio) against the reference, per camera, of a crop ~0.2 m away
    on the wall, well inside its outline (``occlusion`` None: the renderer's default)."""
    rig, scene = Rig(), _slanted_wall_scene()
    opts = {} if occlusion is None else {"fill_occlusion": occlusion}
    renderer = Renderer(rig, fill=fill, **opts)
    res = renderer.render(scene, (0, 0, 0), rng=np.random.default_rng(0))
    rows, cols = (200, 232), (300, 340)
    out = []
    for camera in range(3):
        ref = reference_render(
            rig, scene, (0, 0, 0), camera=camera, rows=rows, cols=cols, samples=96
        )
        fast = res.blurred[camera, rows[0] : rows[1], cols[0] : cols[1]]
        out.append((float(np.sqrt(np.mean((fast - ref) ** 2))), _sad(fast) / _sad(ref)))
    return out


def test_a_near_slanted_surface_without_the_fill_matches_the_reference() -> None:
    """The control of the test below: the layers alone render the wall as the thin-lens
    reference does (measured: RMS 0.005-0.008, sharpness within 9 %)."""
    for rms, ratio in _inside_the_wall(fill=False):
        assert rms < 0.010 and ratio == pytest.approx(1.0, abs=0.12)


def test_a_near_slanted_surface_hides_what_is_behind_it() -> None:
    """The default fill (``"summed"``) keeps the posts and carpet behind the wall hidden
    (measured: RMS 0.005-0.007, sharpness within 8 %)."""
    for rms, ratio in _inside_the_wall(fill=True):
        assert rms < 0.010 and ratio == pytest.approx(1.0, abs=0.12)


def test_the_over_fill_lets_a_near_slanted_surface_turn_see_through() -> None:
    """Why ``"over"`` is no longer the default: the layers of one surface, composited over
    each other, cover less than the surface, and the hidden layer behind fills the rest
    (measured: RMS 0.03-0.05, up to 2.2x the reference's sharpness)."""
    got = _inside_the_wall(fill=True, occlusion="over")
    assert max(rms for rms, _ in got) > 0.02
    assert max(ratio for _, ratio in got) > 1.5


def test_far_floor_texture_does_not_alias() -> None:
    """Rendering at 160x120 must not be sharper than the same view rendered at 640x480 and
    box-averaged 4x4 (the pixel integral): point-sampled texture would be."""
    small = Rig(width_px=160, height_px=120)
    big = Rig()
    a = Renderer(small).render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0)).radiance[1]
    b = Renderer(big).render(carpet_floor(), (0, 0, 0), rng=np.random.default_rng(0)).radiance[1]
    b4 = b.reshape(120, 4, 160, 4).mean(axis=(1, 3))
    for rows in (slice(0, 24), slice(48, 72), slice(96, 120)):
        ratio = _sad(a[rows]) / _sad(b4[rows])
        assert 0.6 < ratio < 1.15, (rows, ratio)


def test_a_misspelt_fill_occlusion_is_named() -> None:
    from focusnav import ConfigError

    with pytest.raises(ConfigError, match=r"fill_occlusion: .* got 'sumed'; did you mean 'summed'"):
        Renderer(Rig(width_px=160, height_px=120), fill_occlusion="sumed")
