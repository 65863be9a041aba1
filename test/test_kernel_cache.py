"""Cold compile of the numba kernels: a warm process loads them in < 2 s, also from a
read-only install (the cache then lives under $XDG_CACHE_HOME/mrig_sim/numba)."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import mrig_sim

PACKAGE = Path(mrig_sim.__file__).resolve().parent
#: a fresh process: import the kernel (numba included), build the default model (not timed:
#: the eigenproblem and the rest of the package), then the first step and sample of the
#: default sensor (exact field, thermal noise): the compiled code is loaded (warm) or
#: compiled (cold) inside these calls
SCRIPT = """
import json, time
t0 = time.perf_counter()
from mrig_sim.dynamics import kernel
t1 = time.perf_counter()
from mrig_sim.params import ParameterSet
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.sensor.core import GyroCore
model = GyroModel.from_parameters(ParameterSet())
t2 = time.perf_counter()
core = GyroCore(ParameterSet(), model=model)
core.advance(1e-3, 0.1, 0.2)
core.sample()
t3 = time.perf_counter()
import os
print(json.dumps({"import_s": t1 - t0, "model_s": t2 - t1, "kernel_s": t3 - t2,
                  "cache_dir": os.environ.get("NUMBA_CACHE_DIR"),
                  "source": kernel.__file__}))
"""


def _run(env: dict, read_only: Path | None = None) -> dict:
    """SCRIPT in a fresh process; ``read_only``: that directory is mounted read-only for it
    (as root a chmod does not stop writes: a read-only bind mount in a mount namespace)."""
    cmd = [sys.executable, "-c", SCRIPT]
    if read_only is not None and os.geteuid() == 0:
        ro = shlex.quote(str(read_only))
        cmd = ["unshare", "--mount", "sh", "-c",
               f"mount --bind {ro} {ro} && mount -o remount,ro,bind {ro} && exec "
               + " ".join(shlex.quote(c) for c in cmd)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600,
                         check=True, cwd=read_only.parent if read_only is not None else None)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_warm_process_starts_the_kernel_in_under_2_s():
    env = dict(os.environ)
    _run(env)                                  # warm the cache (make setup does this too)
    warm = _run(env)
    # importing numba + the kernels and their first calls (the model build and the other
    # imports are not compiled code): the cache's job is this part
    assert warm["import_s"] + warm["kernel_s"] < 2.0, warm


def test_read_only_install_uses_the_user_cache_dir(tmp_path):
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "mrig_sim", ignore=shutil.ignore_patterns("__pycache__"))
    xdg = tmp_path / "xdg"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(xdg), PYTHONDONTWRITEBYTECODE="1")
    for p in [site, *site.rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        cold = _run(env, read_only=site)
        warm = _run(env, read_only=site)
    finally:
        for p in [site, *site.rglob("*")]:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)
    cache = xdg / "mrig_sim" / "numba"
    assert cold["cache_dir"] == str(cache) and warm["cache_dir"] == str(cache), (cold, warm)
    assert any(cache.rglob("*.nbi")), "numba wrote no index into the user cache dir"
    assert not any(site.rglob("*.nbi"))          # nothing next to the read-only sources
    assert warm["import_s"] + warm["kernel_s"] < 2.0, (cold, warm)
    assert warm["kernel_s"] < cold["kernel_s"]   # loaded, not compiled again
