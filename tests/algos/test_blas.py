"""``import pursuit`` asks MKL for its strict mode (pursuit.blas): what keeps a seed batch's
members bit-identical to their seeds alone at more than one thread."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

PROBE = (
    "import os, pursuit, torch; torch.randn(8, 8) @ torch.randn(8, 8); "
    "from pursuit import blas; print(os.environ.get('MKL_CBWR'), blas.strict())"
)


def _probe(**env: str) -> str:
    base = {k: v for k, v in os.environ.items() if k != "MKL_CBWR"}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


@pytest.mark.skipif(not torch.backends.mkl.is_available(), reason="torch without MKL")
def test_import_pursuit_puts_mkl_in_strict_mode() -> None:
    assert _probe() == "AUTO,STRICT True"


@pytest.mark.skipif(not torch.backends.mkl.is_available(), reason="torch without MKL")
def test_a_users_own_mkl_mode_is_kept_and_reported() -> None:
    assert _probe(MKL_CBWR="COMPATIBLE") == "COMPATIBLE False"


def test_strict_is_unknown_without_torch(monkeypatch) -> None:
    from pursuit import blas

    monkeypatch.delitem(sys.modules, "torch")
    assert blas.strict() is None
