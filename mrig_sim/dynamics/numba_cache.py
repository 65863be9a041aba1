"""Where numba keeps the compiled kernels (``@njit(cache=True)``) between processes.

The first process compiles the kernels (~10-20 s here); later ones load them from the cache
(well under a second).  ``make setup`` warms the cache (``python -m mrig_sim.dynamics.warm``).
numba writes the cache next to the sources (``__pycache__``) when that directory is
writable.  For a read-only install (a system prefix, a container image) :func:`configure`
sets ``NUMBA_CACHE_DIR`` to ``$XDG_CACHE_HOME/mrig_sim/numba`` (default
``~/.cache/mrig_sim/numba``), unless the user set ``NUMBA_CACHE_DIR`` already.  If that is
not writable either, the kernels are compiled in every process (slow start, same results).

Development note: numba keys a cached function on its own source file only.  After editing
``terms.py`` or ``exact_electrostatics.py`` also touch ``kernel.py`` (or delete
``mrig_sim/dynamics/__pycache__/*.nb*``) so that the kernels that inline them recompile.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: the package directory whose ``__pycache__`` numba uses by default
PACKAGE_DIR = Path(__file__).resolve().parent


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/mrig_sim/numba`` (``~/.cache`` when XDG_CACHE_HOME is unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mrig_sim" / "numba"


def _writable(path: Path) -> bool:
    probe = path / "__pycache__"
    target = probe if probe.is_dir() else path
    return os.access(target, os.W_OK | os.X_OK)


def configure() -> str | None:
    """Set the cache directory when the sources' one is not writable; returns the directory
    chosen (None: numba's default next to the sources, or the user's NUMBA_CACHE_DIR)."""
    if os.environ.get("NUMBA_CACHE_DIR") or _writable(PACKAGE_DIR):
        return None
    path = user_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    if "numba" in sys.modules:          # numba read its config already: update it
        import numba.core.config as config  # noqa: PLC0415

        config.CACHE_DIR = str(path)
    return str(path)
