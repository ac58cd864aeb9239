"""The builder kernels' compiled code holds no masked vector moves or gathers (slow on AMD's Zen 3).

clang turned the bins' min-and-store into ``vmaskmovps`` once, and the
build took 1.7x as long on an EPYC (``bin_centroids``); the oracle is the
disassembly of the module's cached object file.  Skipped where there is no
``objdump`` or the CPU has no AVX (no such instructions can be made there).
"""

from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess

import pytest
import warp as wp

from wtrace.kernels import build

SLOW = re.compile(r"\b(v(p)?maskmov\w*|v(p)?gather\w*)\b")


def _has_avx() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return " avx" in f.read()
    except OSError:
        return False


@pytest.mark.skipif(shutil.which("objdump") is None or not _has_avx(), reason="needs objdump and an AVX CPU")
def test_build_module_has_no_masked_moves_or_gathers():
    module = build.build_kernel.module
    wp.load_module(module, device="cpu")
    folder = os.path.join(wp.config.kernel_cache_dir, module.get_module_identifier(block_dim=1))  # CPU: 1-thread blocks
    objects = glob.glob(os.path.join(folder, "*.o"))
    assert objects, "the build module's object file is not in the kernel cache"
    for path in objects:
        asm = subprocess.run(["objdump", "-d", "--no-show-raw-insn", path], capture_output=True, text=True,
                             check=True).stdout
        assert "build_kernel" in asm
        slow = sorted({m.group(1) for m in SLOW.finditer(asm)})
        assert not slow, f"{os.path.basename(path)}: {slow}"
