"""The slow-flow dynamics.  Importing the package first points numba's on-disk cache at a
writable place (:func:`mrig_sim.dynamics.numba_cache.configure`) before numba is imported."""

from .numba_cache import configure as _configure_numba_cache

_configure_numba_cache()
