"""The pursuit–evasion world: pure batched kernels (core) inside a thin stateful shell (vector).

The kernels are compiled by numba and cached on disk. numba keys its cache on the file of
each compiled function only, so an edit to a kernel that another one inlines would leave
stale machine code behind; the cache therefore lives in a folder named after a hash of all
kernel sources and the numba version, under ``~/.cache/pursuit/numba`` (``XDG_CACHE_HOME``
is honoured; ``PURSUIT_NUMBA_CACHE`` overrides the parent folder).
"""

import hashlib
import os
from pathlib import Path

import numba

_HERE = Path(__file__).parent


def _cache_dir() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for src in sorted(_HERE.glob("*.py")):
        h.update(src.name.encode() + src.read_bytes())
    # A user cache folder, not the package's: site-packages may be read-only.
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    root = os.environ.get("PURSUIT_NUMBA_CACHE") or os.path.join(xdg, "pursuit", "numba")
    return str(Path(root) / h.hexdigest()[:16])


CACHE_DIR = _cache_dir()
COMPILE_NOTE = (
    "pursuit: compiling the environment kernels once (about a minute); later runs start at once"
)
_announced = False


def announce_compile() -> None:
    """Say on stderr, once per process, that the kernels are about to compile, when
    numba's cache holds none of them yet (the first run after an install or an upgrade)."""
    global _announced
    if _announced:
        return
    _announced = True
    cached = [any(Path(CACHE_DIR).glob(f"*/core.{k}-*.nbi")) for k in ("_reset_loop", "_step_loop")]
    if not all(cached):
        import sys

        print(COMPILE_NOTE, file=sys.stderr, flush=True)


_previous = numba.config.CACHE_DIR  # type: ignore[attr-defined]
numba.config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]  # read when each @njit(cache=True) is decorated
try:
    from pursuit.env.core import SpawnError, StepOut, TeamObs, reset, step
    from pursuit.env.params import EnvParams, make_params
    from pursuit.env.state import EnvState
finally:
    numba.config.CACHE_DIR = _previous  # type: ignore[attr-defined]

__all__ = [
    "EnvParams",
    "EnvState",
    "SpawnError",
    "StepOut",
    "TeamObs",
    "announce_compile",
    "make_params",
    "reset",
    "step",
]
