"""The rig: thin-lens optics, floor geometry, the floor prediction and ``focusnav rig``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from focusnav import ConfigError, Rig, blur_diameter_m
from focusnav.cli import main
from focusnav.rig import FloorPrediction, _sad_table

PAPER = Rig()


# ------------------------------------------------------------------- optics
def test_existing_names_are_kept() -> None:
    for name in (
        "blur_px",
        "focal_px",
        "image_distance_m",
        "crossovers_m",
        "camera_offsets",
        "with_updates",
    ):
        assert callable(getattr(PAPER, name))
    assert PAPER.grid == (5, 8) and PAPER.focus_m == (0.4, 1.0, 2.0)
    assert (PAPER.height_m, PAPER.pitch_deg) == (0.82, 35.0)


def test_blur_diameter_hand_value() -> None:
    # c = f^2 |d - s| / (N d (s - f)) = 0.012^2 * 0.6 / (1.4 * 0.4 * 0.988)
    c = float(blur_diameter_m(0.4, 1.0, focal_length_m=0.012, f_number=1.4))
    assert c == pytest.approx(1.561596e-4, rel=1e-6)
    assert float(PAPER.blur_px(0.4, 1)) == pytest.approx(1.561596e-4 / 13.75e-6, rel=1e-6)
    assert float(blur_diameter_m(np.inf, 2.0, focal_length_m=0.012, f_number=1.4)) == (
        pytest.approx(0.012**2 / (1.4 * 1.988))
    )


def test_crossovers_of_the_papers_rig() -> None:
    c = PAPER.crossovers_m()
    assert [round(x, 3) for x in c] == [0.569, 1.332]
    # equal blur there, and independent of N
    for i, x in enumerate(c):
        assert float(PAPER.blur_px(x, i)) == pytest.approx(float(PAPER.blur_px(x, i + 1)))
    assert PAPER.with_updates(f_number=4.0).crossovers_m() == pytest.approx(c)


# ----------------------------------------------------------- floor geometry
@pytest.mark.parametrize("camera", [0, 1, 2])
@pytest.mark.parametrize(("h", "pitch"), [(0.82, 35.0), (0.7, 25.0), (1.3, 60.0)])
def test_floor_depth_lands_on_the_floor(camera: int, h: float, pitch: float) -> None:
    rig = Rig(height_m=h, pitch_deg=pitch)
    z = rig.floor_depth_m(camera)
    th = math.radians(pitch)
    # the ray through each row centre, scaled to axial depth z, must end at height 0
    v = np.arange(rig.height_px) + 0.5 - rig.height_px / 2
    y_n = v * (rig.sensor_height_m / rig.height_px) / rig.image_distance_m(camera)
    # world (forward, up): axis (cos th, -sin th); image-down (-sin th, -cos th)
    up = h + z * (-math.sin(th) + y_n * -math.cos(th))
    assert np.allclose(up, 0.0, atol=1e-12)
    assert np.all(np.diff(1.0 / z) > 0)  # 1/z linear, increasing down the image


def test_rows_above_the_horizon_see_no_floor() -> None:
    pred = Rig(pitch_deg=5.0).floor_prediction()
    assert pred.labels[0] == -1 and math.isnan(pred.margin[0])
    assert np.all(np.isinf(pred.depth_m[0])) and np.isinf(pred.depth_m[1, 1])
    d = pred.to_dict()
    assert d["floor_labels"][0] == -1 and d["floor_margin"][0] is None
    assert d["floor_depth_m"][0] == [None, None] and d["floor_depth_m"][1][1] is None
    json.dumps(d)  # JSON-ready


# ------------------------------------------------------- floor prediction
def test_paper_defaults_give_fff_mm_and_070_gives_ff_mmm() -> None:
    assert PAPER.floor_labels() == (0, 0, 0, 1, 1)
    assert PAPER.with_updates(height_m=0.70).floor_labels() == (0, 0, 1, 1, 1)
    assert all(isinstance(x, int) for x in PAPER.floor_labels())


def test_prediction_contents() -> None:
    p = PAPER.floor_prediction()
    assert isinstance(p, FloorPrediction)
    assert p.image_rows == ((0, 96), (96, 192), (192, 288), (288, 384), (384, 480))
    assert p.depth_m.shape == (5, 2) and p.sharpness.shape == (3, 5)
    assert np.all(p.depth_m[:, 0] < p.depth_m[:, 1])
    assert np.all(p.depth_m[1:, 1] == p.depth_m[:-1, 0])  # rows tile the floor
    assert p.depth_m[0, 1] == pytest.approx(
        0.82
        / (
            math.sin(math.radians(35))
            - 240 * 13.75e-6 / PAPER.image_distance_m(1) * math.cos(math.radians(35))
        )
    )
    assert np.all(p.margin >= 1.0)
    # margin = best / runner-up of the per-camera sums (here means over equal row counts)
    srt = np.sort(p.sharpness, axis=0)
    assert np.allclose(p.margin, srt[-1] / srt[-2])
    assert np.array_equal(p.labels, 2 - np.argmax(p.sharpness, axis=0))
    # rows far from a crossover have more margin than the ones next to it
    assert p.margin[0] > p.margin[1] > p.margin[2] and p.margin[4] > p.margin[3]


def test_ambiguous_rows_are_those_containing_a_crossover() -> None:
    assert PAPER.floor_prediction().ambiguous.tolist() == [False, False, True, False, False]
    for h in (0.5, 0.7, 0.85, 1.2):
        p = PAPER.with_updates(height_m=h).floor_prediction()
        want = [any(a < c < b for c in p.crossovers_m) for a, b in p.depth_m]
        assert p.ambiguous.tolist() == want
    assert PAPER.with_updates(height_m=0.85).floor_prediction().ambiguous[3]


def test_the_envelope_edges_are_where_the_margin_vanishes() -> None:
    lo, hi = PAPER.height_range_m()
    inside = PAPER.with_updates(height_m=hi - 1e-4).floor_prediction()
    outside = PAPER.with_updates(height_m=hi + 1e-4).floor_prediction()
    assert inside.labels.tolist() == [0, 0, 0, 1, 1]
    assert outside.labels.tolist() == [0, 0, 0, 0, 1]
    assert inside.margin[3] == pytest.approx(1.0, abs=2e-3)
    below = PAPER.with_updates(height_m=lo - 1e-4).floor_prediction()
    assert below.labels.tolist() == [0, 0, 1, 1, 1]
    assert PAPER.with_updates(height_m=lo + 1e-4).floor_prediction().margin[2] < 1.002


# DESIGN §4: at 35 degrees FFF/MM needs h = 0.76-0.88 m, exact at 0.82 m; at h = 0.70 m it
# needs pitch 25.7-31.7 degrees. The closed forms put the medium/far crossover c at a row's
# centre (1/z is linear in the row, so the row's mean dioptre is at its centre):
# h_low = c sin(35), h_high = c (sin 35 + y3 cos 35), pitch_high = asin(0.70 / c) and
# pitch_low solves sin(p) + y3 cos(p) = 0.70 / c, with y3 = 96 px / image distance
# (row 3's centre). The last one gives 25.3 degrees, not DESIGN's 25.7: DESIGN's lower
# pitch bound disagrees with its own formula by 0.4 degrees (its other three figures agree).
def _closed_forms() -> tuple[float, float, float, float, float]:
    c = PAPER.crossovers_m()[1]
    th = math.radians(35)
    y3 = 96 * 13.75e-6 / PAPER.image_distance_m(1)
    h_lo = c * math.sin(th)
    h_hi = c * (math.sin(th) + y3 * math.cos(th))
    p_hi = math.degrees(math.asin(0.70 / c))
    # sin p + y3 cos p = A sin(p + phi), A = sqrt(1 + y3^2), phi = atan(y3)
    p_lo = math.degrees(math.asin(0.70 / c / math.hypot(1, y3)) - math.atan(y3))
    y_b = 48 * 13.75e-6 / PAPER.image_distance_m(1)
    h_b = c * (math.sin(th) + y_b * math.cos(th))
    return h_lo, h_hi, p_lo, p_hi, h_b


def test_height_envelope_matches_design() -> None:
    h_lo, h_hi, _, _, h_b = _closed_forms()
    lo, hi = PAPER.height_range_m()
    assert (round(lo, 2), round(hi, 2)) == (0.76, 0.88)  # DESIGN §4
    assert lo == pytest.approx(h_lo, abs=2e-3) and hi == pytest.approx(h_hi, abs=2e-3)
    assert PAPER.boundary_height_m() == pytest.approx(h_b, rel=1e-12)
    assert round(PAPER.boundary_height_m(), 2) == 0.82  # DESIGN: exact at 0.82 m
    # a stricter margin narrows the envelope from both sides
    slo, shi = PAPER.height_range_m(min_margin=1.03)
    assert lo < slo < PAPER.boundary_height_m() < shi < hi


def test_pitch_envelope_at_070() -> None:
    _, _, p_lo, p_hi, _ = _closed_forms()
    lo, hi = PAPER.with_updates(height_m=0.70).pitch_range_deg()
    assert round(hi, 1) == 31.7  # DESIGN §4
    assert hi == pytest.approx(p_hi, abs=0.05)
    assert lo == pytest.approx(p_lo, abs=0.1)
    assert round(lo, 1) == 25.3  # DESIGN says 25.7; see the comment above


def test_other_patterns_and_impossible_ones() -> None:
    """All-close (a low mount) is possible up to the height that puts the close/medium
    crossover at the top row's centre (the closed form as in ``_closed_forms``, row 0's
    centre 192 px above the image centre); a non-monotone pattern is impossible."""
    lo_hi = PAPER.height_range_m(pattern=(2, 2, 2, 2, 2))
    assert lo_hi is not None
    c = PAPER.crossovers_m()[0]
    th = math.radians(35)
    y0 = 192 * 13.75e-6 / PAPER.image_distance_m(1)
    h_hi = c * (math.sin(th) - y0 * math.cos(th))  # 0.2251 m
    assert lo_hi[1] == pytest.approx(h_hi, abs=2e-3)
    # down to where the floor is a few focal lengths from the lens (the search's bottom)
    assert lo_hi[0] < 0.02
    assert PAPER.height_range_m(pattern=(0, 1, 0, 1, 0)) is None
    with pytest.raises(ConfigError, match="pattern: expected 5 integer labels"):
        PAPER.height_range_m(pattern=(0, 1))
    with pytest.raises(ConfigError, match="min_margin"):
        PAPER.height_range_m(min_margin=0.9)


def test_more_cameras_and_other_grids() -> None:
    four = Rig(focus_m=(0.4, 0.7, 1.2, 2.0))
    assert len(four.crossovers_m()) == 3
    labels = four.floor_labels()
    assert all(0 <= x <= 3 for x in labels) and list(labels) == sorted(labels)
    odd = Rig(grid=(7, 5), height_px=481)
    p = odd.floor_prediction()
    assert len(p.labels) == 7 and p.image_rows[-1] == (412, 481)
    assert odd.paper_pattern() == (0, 0, 0, 0, 0, 1, 1)
    assert Rig(grid=(2, 8)).paper_pattern() == (1, 1)


# -------------------------------------------------------- sharpness model
def test_sad_table_is_normalised_and_decreasing() -> None:
    b, s = _sad_table(0.5)
    assert b[0] == 0.0 and s[0] == 1.0
    sel = b <= 100
    assert np.all(np.diff(s[sel]) < 0)
    # scale invariance of the texture: SAD ~ 1 / blur for blurs well above a pixel
    mid = (b >= 5) & (b <= 50)
    prod = s[mid] * b[mid]
    assert prod.max() / prod.min() < 1.25


def test_sad_table_matches_a_rendered_texture() -> None:
    """Monte Carlo cross-check: blur one seeded texture with the same filters."""
    from scipy import special

    rng = np.random.default_rng(20240601)
    n = 512
    k = np.fft.fftfreq(n)
    kx, ky = np.meshgrid(k, k, indexing="xy")
    rho = np.hypot(kx, ky)
    amp = np.where(rho > 0, 1.0 / np.where(rho > 0, rho, 1.0), 0.0)
    spec = amp * np.fft.fft2(rng.standard_normal((n, n)))
    gauss = np.exp(-2.0 * (math.pi * 0.5 * rho) ** 2)

    def sad(diameter: float) -> float:
        x = math.pi * diameter * rho
        otf = np.where(x > 0, 2.0 * special.j1(x) / np.where(x > 0, x, 1.0), 1.0)
        img = np.fft.ifft2(spec * gauss * otf).real
        return float(np.abs(np.diff(img, axis=1)).mean() + np.abs(np.diff(img, axis=0)).mean())

    b, s = _sad_table(0.5)
    s0 = sad(0.0)
    for d in (1.0, 3.0, 8.0, 20.0):
        assert sad(d) / s0 == pytest.approx(float(np.interp(d, b, s)), rel=0.03)


# -------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"height_m": -1.0}, "Rig.height_m"),
        ({"focus_m": (1.0, 0.4)}, "Rig.focus_m"),
        ({"focus_m": (1.0,)}, "Rig.focus_m"),
        ({"pitch_deg": 95.0}, "Rig.pitch_deg"),
        ({"grid": (5, 0)}, "Rig.grid"),
        ({"width_px": 1}, "Rig.width_px"),
    ],
)
def test_bad_rig_values(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Rig(**kw)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=match):  # still a ValueError
        Rig(**kw)  # type: ignore[arg-type]


def test_with_updates_rejects_unknown_names() -> None:
    with pytest.raises(ConfigError, match="no parameter 'hieght_m'; did you mean 'height_m'"):
        PAPER.with_updates(hieght_m=1.0)
    with pytest.raises(ConfigError, match="base_blur_px"):
        PAPER.floor_prediction(base_blur_px=-1)
    with pytest.raises(ConfigError, match="camera"):
        PAPER.floor_depth_m(3)


# --------------------------------------------------------------------- CLI
def _json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(["rig", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_json_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys)
    assert [round(c, 3) for c in out["crossovers_m"]] == [0.569, 1.332]
    assert out["floor_labels"] == [0, 0, 0, 1, 1]
    assert len(out["floor_margin"]) == 5 and all(m >= 1 for m in out["floor_margin"])
    assert len(out["floor_depth_m"]) == 5 and all(a < b for a, b in out["floor_depth_m"])
    assert out["floor_ambiguous"] == [False, False, True, False, False]
    pp = out["paper_pattern"]
    assert pp["matches"] is True and pp["labels"] == [0, 0, 0, 1, 1]
    assert [round(x, 2) for x in pp["height_range_m"]] == [0.76, 0.88]
    assert round(pp["boundary_height_m"], 2) == 0.82


def test_cli_height_070(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, "--height", "0.70")
    assert out["floor_labels"] == [0, 0, 1, 1, 1]
    assert out["paper_pattern"]["matches"] is False
    assert round(out["paper_pattern"]["pitch_range_deg"][1], 1) == 31.7


def test_cli_options_reach_the_rig(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(
        capsys,
        "--focal-length",
        "8",
        "--f-number",
        "2",
        "--sensor",
        "6.4x4.8",
        "--resolution",
        "320x240",
        "--focus",
        "0.5,1.5",
        "--height",
        "0.5",
        "--pitch",
        "40",
        "--grid",
        "4x6",
    )
    rig = out["rig"]
    assert rig["focal_length_m"] == pytest.approx(0.008) and rig["f_number"] == 2.0
    assert rig["sensor_m"] == pytest.approx([0.0064, 0.0048])
    assert rig["resolution_px"] == [320, 240] and rig["focus_m"] == [0.5, 1.5]
    assert (rig["height_m"], rig["pitch_deg"], rig["grid"]) == (0.5, 40.0, [4, 6])
    assert len(out["floor_labels"]) == 4 and len(out["crossovers_m"]) == 1
    expect = Rig(
        focal_length_m=0.008,
        f_number=2,
        sensor_width_m=0.0064,
        sensor_height_m=0.0048,
        width_px=320,
        height_px=240,
        focus_m=(0.5, 1.5),
        height_m=0.5,
        pitch_deg=40,
        grid=(4, 6),
    ).floor_labels()
    assert tuple(out["floor_labels"]) == expect


def test_cli_text_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rig"]) == 0
    text = capsys.readouterr().out
    assert "crossovers: 0.569 m (2|1), 1.332 m (1|0)" in text
    assert "floor reads FFFMM" in text and "0 far" in text and "1 medium" in text
    assert "crossover 1.332 m inside the row" in text
    assert "height 0.764-0.883 m" in text


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--height", "-1"], "--height"),
        (["--height", "tall"], "--height"),
        (["--sensor", "8.8"], "--sensor"),
        (["--resolution", "640x48.5"], "--resolution"),
        (["--grid", "5x0"], "--grid"),
        (["--focus", "1,0.4"], "--focus"),
        (["--focus", "0.005,1"], "--focus"),
        (["--focal-length", "nan"], "--focal-length"),
        (["--f-number", "0"], "--f-number"),
        (["--pitch", "95"], "--pitch"),
        (["--min-margin", "0.5"], "--min-margin"),
        (["--resolution", "10x10"], "--resolution/--grid"),  # regions depth_map refuses
        (["--grid", "1000x1000"], "--resolution/--grid"),
    ],
)
def test_cli_bad_values_exit_2_naming_the_option(
    capsys: pytest.CaptureFixture[str], argv: list[str], option: str
) -> None:
    assert main(["rig", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"focusnav: error: {option}:")
    assert "Traceback" not in err


def test_cli_a_misspelt_option_gets_its_commands_usage_and_the_closest_option(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["rig", "--heigth", "0.7"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: focusnav rig ")  # the sub-command's usage, not the top's
    assert "focusnav rig: error: unrecognized arguments: --heigth 0.7" in err
    assert "did you mean --height?" in err
    assert main(["rig", "--zzz"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --zzz" in err and "did you mean" not in err
    assert main(["--zzz"]) == 2
    assert capsys.readouterr().err.startswith("usage: focusnav [-h]")


@pytest.mark.parametrize("bad", [None, [1.0, None], "2.0", True, [1, "a"]])
def test_blur_diameter_refuses_what_is_not_a_distance(bad: object) -> None:
    """None, text and bools had become nan, a number or 0 m by way of np.asarray."""
    with pytest.raises(ConfigError, match="distance_m: expected distances in metres"):
        blur_diameter_m(bad, 1.0, focal_length_m=0.012, f_number=1.4)  # type: ignore[arg-type]
