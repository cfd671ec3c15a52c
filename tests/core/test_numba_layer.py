"""The parallel kernels ask numba for a threading layer that does not warn on stderr."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = (
    "import gatsbi_cli.inspect._surface_kernels, gatsbi_cli.grid._kernels_mt, numba;"
    "print(' '.join(numba.config.THREADING_LAYER_PRIORITY))"
)


def _probe(**env: str) -> str:
    e = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", PROBE], env=e, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_tbb_comes_last_unless_the_user_chose() -> None:
    assert _probe() == "omp workqueue tbb"
    assert _probe(NUMBA_THREADING_LAYER_PRIORITY="tbb omp workqueue") == "tbb omp workqueue"
