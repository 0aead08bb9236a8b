"""The C kernel's AVX2 build and its baseline build give the same bits."""

from __future__ import annotations

import json
import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from _render_helpers import load_benchmark

from focusnav.sim.render import _fast

SOURCE = Path(__file__).resolve().parents[3] / "src" / "focusnav" / "sim" / "render" / "_ckernel.c"

built = pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
avx2 = pytest.mark.skipif(
    not _fast.available() or _fast.isa() != "avx2", reason="the kernel runs its baseline build here"
)


def _build_baseline(source: Path, out: Path) -> Path:
    """``source`` built without the AVX2 versions (setup.py's flags), as ``out``."""
    cc = shutil.which(str(sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    if cc is None or not source.is_file():
        pytest.skip("no C compiler or no kernel source")
    flags = ["-O3", "-std=c99", "-fno-math-errno", "-fno-trapping-math", "-fPIC", "-shared"]
    includes = [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}"]
    subprocess.run(
        [cc, *flags, "-DFOCUSNAV_NO_CLONES", *includes, str(source), "-o", str(out)],
        check=True,
        capture_output=True,
    )
    return out


def _installed() -> str:
    assert _fast._ck is not None
    return str(_fast._ck.__file__)


@built
def test_the_kernel_names_its_instruction_set() -> None:
    assert _fast.isa() in ("avx2", "default")


@avx2
def test_the_avx2_build_renders_the_baseline_builds_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    baseline = _build_baseline(SOURCE, tmp_path / "baseline.so")
    bench = load_benchmark("bench_kernel_ab")
    # two distinct builds side by side (the installed one is also the renderer's own)
    base_mod, inst_mod = bench.load_kernel(baseline), bench.load_kernel(Path(_installed()))
    assert (base_mod.isa(), inst_mod.isa(), _fast.isa()) == ("default", "avx2", "avx2")
    assert bench.main([str(baseline), _installed(), "--what", "render", "--rounds", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["before_isa"], out["after_isa"]) == ("default", "avx2")
    assert out["same_output"] is True


@avx2
def test_the_comparison_tells_a_changed_kernel_apart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # at most two texture probes instead of four: other pixels where the floor recedes
    text = SOURCE.read_text()
    assert "#define MAX_ANISO 4\n" in text
    changed = tmp_path / "changed.c"
    changed.write_text(text.replace("#define MAX_ANISO 4\n", "#define MAX_ANISO 2\n"))
    bench = load_benchmark("bench_kernel_ab")
    so = _build_baseline(changed, tmp_path / "changed.so")
    assert bench.main([str(so), _installed(), "--what", "cast", "--rounds", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["same_output"] is False
