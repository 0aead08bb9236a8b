"""The C kernel's AVX2 build and its baseline build give the same bits."""

from __future__ import annotations

import json
import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from conftest import load_benchmark

from focusnav.sim.render import _fast

SOURCE = Path(__file__).resolve().parents[3] / "src" / "focusnav" / "sim" / "render" / "_ckernel.c"


@pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
def test_the_kernel_names_its_instruction_set() -> None:
    assert _fast.isa() in ("avx2", "default")


@pytest.mark.skipif(not _fast.available(), reason="C kernel not built")
@pytest.mark.skipif(_fast.isa() != "avx2", reason="the kernel runs its baseline build here")
def test_the_avx2_build_renders_the_baseline_builds_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cc = shutil.which(str(sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    if cc is None or not SOURCE.is_file():
        pytest.skip("no C compiler or no kernel source")
    baseline = tmp_path / "baseline.so"
    flags = ["-O3", "-std=c99", "-fno-math-errno", "-fno-trapping-math", "-fPIC", "-shared"]
    includes = [f"-I{sysconfig.get_paths()['include']}", f"-I{np.get_include()}"]
    subprocess.run(
        [cc, *flags, "-DFOCUSNAV_NO_CLONES", *includes, str(SOURCE), "-o", str(baseline)],
        check=True,
        capture_output=True,
    )
    bench = load_benchmark("bench_kernel_ab")
    assert bench.load_kernel(baseline).isa() == "default"
    assert _fast._ck is not None
    installed = str(_fast._ck.__file__)
    assert bench.main([str(baseline), installed, "--what", "render", "--rounds", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["same_output"] is True
