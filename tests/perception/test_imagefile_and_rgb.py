"""read_image (focusnav.io.imagefile) and split_rgb."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from focusnav import InputError
from focusnav.io.imagefile import read_image
from focusnav.perception import split_rgb


def test_grey_and_rgb_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 256, (12, 17), dtype=np.uint8)
    Image.fromarray(grey).save(tmp_path / "g.png")
    np.testing.assert_array_equal(read_image(tmp_path / "g.png"), grey)
    rgb = rng.integers(0, 256, (12, 17, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    got = read_image(tmp_path / "c.png", mode="rgb")
    np.testing.assert_array_equal(got, rgb)  # R, G, B order, not BGR
    assert got.flags.c_contiguous and got.flags.writeable


def test_sixteen_bit_grey_is_kept(tmp_path):
    a = (np.arange(20 * 10, dtype=np.uint16).reshape(10, 20) * 300).astype(np.uint16)
    Image.fromarray(a).save(tmp_path / "a16.png")
    got = read_image(tmp_path / "a16.png")
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, a)


def test_colour_file_read_as_grey_uses_luma(tmp_path):
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[..., 1] = 200
    Image.fromarray(rgb).save(tmp_path / "green.png")
    g = read_image(tmp_path / "green.png")
    assert g.shape == (4, 4) and g.dtype == np.uint8
    assert abs(int(g[0, 0]) - round(200 * 0.587)) <= 1


def test_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match=r"missing\.png: no such file"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(InputError, match="is a directory"):
        read_image(tmp_path)
    txt = tmp_path / "notes.png"
    txt.write_text("hello")
    with pytest.raises(InputError, match=r"notes\.png: not a readable image"):
        read_image(txt)
    rng = np.random.default_rng(1)
    Image.fromarray(rng.integers(0, 256, (64, 64), dtype=np.uint8)).save(tmp_path / "t.png")
    data = (tmp_path / "t.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.png: corrupt or truncated"):
        read_image(tmp_path / "cut.png")
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(tmp_path / "grey.png")
    with pytest.raises(InputError, match=r"grey\.png: is a greyscale image"):
        read_image(tmp_path / "grey.png", mode="rgb")


def test_size_checked_before_decoding(tmp_path, monkeypatch):
    Image.fromarray(np.zeros((100, 200), np.uint8)).save(tmp_path / "big.png")
    decoded = []
    real_load = Image.Image.load

    def spy(self):
        decoded.append(True)
        return real_load(self)

    monkeypatch.setattr(Image.Image, "load", spy)
    with pytest.raises(InputError, match=r"big.png: image is 200x100 = 20000 pixels, more than"):
        read_image(tmp_path / "big.png", max_pixels=19_999)
    assert not decoded  # rejected from the header alone
    assert read_image(tmp_path / "big.png", max_pixels=20_000).shape == (100, 200)


def test_split_rgb_layout_and_errors():
    frame = np.zeros((4, 5, 3), np.uint8)
    frame[..., 0], frame[..., 1], frame[..., 2] = 1, 2, 3
    frame.flags.writeable = False
    st = split_rgb(frame)
    assert st.shape == (3, 4, 5) and st.flags.c_contiguous
    assert (st[0] == 1).all() and (st[1] == 2).all() and (st[2] == 3).all()  # R = nearest
    with pytest.raises(InputError, match="got a greyscale image"):
        split_rgb(np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match=r"got shape \(4, 5, 4\)"):
        split_rgb(np.zeros((4, 5, 4), np.uint8))
    with pytest.raises(InputError, match=r"clip\.png: expected"):
        split_rgb(np.zeros((4, 5, 2), np.uint8), name="clip.png")
    with pytest.raises(InputError, match="expected an \\(H, W, 3\\) ndarray, got list"):
        split_rgb([[1, 2, 3]])


def test_split_rgb_is_where_the_colour_frame_error_points():
    # depth_map's colour-frame error names focusnav.split_rgb: it must exist there
    import focusnav

    assert focusnav.split_rgb is split_rgb
