"""Hostile inputs (rejected before allocating) and bad command-line input (exit 2, a message,
no traceback)."""

from __future__ import annotations

import struct
import subprocess
import sys
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest

from focusnav import ConfigError, InputError
from focusnav.cli import main
from focusnav.io.imagefile import read_image


def _png(width: int, height: int, payload: bytes = b"") -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)  # 8-bit greyscale
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(payload))
        + chunk(b"IEND", b"")
    )


def test_huge_image_header_rejected_before_allocating(tmp_path: Path) -> None:
    p = tmp_path / "bomb.png"
    p.write_bytes(_png(100_000, 100_000))  # claims 10 GB of pixels, holds none
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"bomb\.png"):
            read_image(p)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20_000_000  # nowhere near the 10 GB the header claims


def test_corrupt_image_file(tmp_path: Path) -> None:
    good = _png(8, 8, b"".join(b"\x00" + bytes(range(8)) for _ in range(8)))
    assert read_image(_write(tmp_path / "ok.png", good)).shape == (8, 8)
    for name, data in [
        ("truncated.png", good[: len(good) // 2]),
        ("garbage.png", b"\x89PNG\r\n\x1a\n" + b"\xff" * 64),
        ("empty.png", b""),
        ("text.png", b"hello"),
    ]:
        with pytest.raises(InputError, match=name):
            read_image(_write(tmp_path / name, data))


def _write(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


_SCENARIO = """name = "nested"
[world]
bounds = [-1.0, -1.0, 1.0, 1.0]
[[world.floors]]
rect = [-1.0, -1.0, 1.0, 1.0]
"""


def test_deeply_nested_world_file_rejected(tmp_path: Path) -> None:
    from focusnav.sim.scenarios import load_scenario

    ok = _write(tmp_path / "ok.toml", _SCENARIO.encode())
    assert load_scenario(ok).name == "nested"
    deep = 100_000
    p = _write(
        tmp_path / "deep.toml", (_SCENARIO + "junk = " + "[" * deep + "]" * deep + "\n").encode()
    )
    with pytest.raises(ConfigError, match=r"deep\.toml: nested deeper than 32"):
        load_scenario(p)
    p = _write(
        tmp_path / "inline.toml",
        (_SCENARIO + "junk = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n").encode(),
    )
    with pytest.raises(ConfigError, match="nested deeper"):
        load_scenario(p)
    # brackets inside strings and comments do not count
    text = _SCENARIO.replace('name = "nested"', 'name = "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["')
    p = _write(tmp_path / "strings.toml", (text + "# " + "[" * 100 + "\n").encode())
    assert load_scenario(p).name.startswith("[[[")


def test_huge_world_file_rejected_before_reading(tmp_path: Path) -> None:
    from focusnav.sim.scenarios import MAX_FILE_BYTES, load_scenario

    p = tmp_path / "huge.toml"
    with p.open("wb") as fh:
        fh.write(_SCENARIO.encode())
        fh.seek(MAX_FILE_BYTES + 10)
        fh.write(b"\n")  # sparse: no real disk use
    with pytest.raises(ConfigError, match="larger than"):
        load_scenario(p)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["depth", "missing-0.png", "missing-1.png"], "missing-0.png: no such file"),
        (["depth"], "error: expected at least 2 image files (nearest focus first)"),
        (["depth", "--grid", "banana", "a.png", "b.png"], "--grid: expected ROWSxCOLS"),
        (["no-such-command"], "invalid choice"),
    ],
)
def test_cli_bad_input_exit_2_message_no_traceback(argv, message, capsys) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err


def test_cli_corrupt_image_exit_2(tmp_path: Path, capsys) -> None:
    bad = _write(tmp_path / "bad.png", b"\x89PNG\r\n\x1a\nnot really")
    good = tmp_path / "good.png"
    import imageio.v3 as iio

    iio.imwrite(good, np.zeros((48, 64), np.uint8))
    assert main(["depth", str(bad), str(good)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("focusnav: error:") and "bad.png" in err and "Traceback" not in err


def test_cli_bad_fault_and_safety_setting_exit_2(capsys) -> None:
    from focusnav.cli import build_parser

    cmds = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    if "sim" not in cmds:
        pytest.skip("focusnav sim is not there yet")
    assert main(["sim", "--duration", "1", "--fault", "blak:camera=1"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'black'" in err and "Traceback" not in err
    assert main(["sim", "--duration", "1", "--set", "safety.frame_timout_s=0.5"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'frame_timeout_s'" in err and "Traceback" not in err


def test_cli_subprocess_no_traceback(tmp_path: Path) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "focusnav",
            "depth",
            str(tmp_path / "x.png"),
            str(tmp_path / "y.png"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "focusnav: error:" in r.stderr and "Traceback" not in r.stderr
