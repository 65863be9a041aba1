"""The registry of the figures (number -> plan, draw) and the driver of ``mrig-sim figures``:
:func:`make_figures` writes the PNGs and ``figures.json``, :func:`figure_notes` reads it back.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    CONTINUATION_NOTE,
    FIGURES,
    FILE_NAMES,
    NOTES_FILE,
    PAPER_CAPTIONS,
    Context,
    Settings,
)
from mrig_sim.analysis.figures.fig17_transition_curves import draw_17, plan_17
from mrig_sim.analysis.figures.fig18_frequency_response import draw_18, plan_18
from mrig_sim.analysis.figures.fig20_limit_cycle import draw_20, plan_20
from mrig_sim.analysis.figures.fig21_rate_vs_omega import draw_21, plan_21
from mrig_sim.analysis.figures.fig22_rate_vs_voltage import draw_22, plan_22
from mrig_sim.analysis.figures.fig23_rate_vs_defects import draw_23, plan_23
from mrig_sim.analysis.figures.operating_point import find_operating_point
from mrig_sim.analysis.figures.tasks import run_all
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet

PLANS: dict[int, tuple[Callable, Callable]] = {
    17: (plan_17, draw_17), 18: (plan_18, draw_18), 20: (plan_20, draw_20),
    21: (plan_21, draw_21), 22: (plan_22, draw_22), 23: (plan_23, draw_23)}


# --------------------------------------------------------------------------------------- driver

def parse_only(text: str | None) -> tuple[int, ...]:
    """``"17,18"`` -> (17, 18); ``None`` -> every figure.  ValueError on unknown numbers."""
    if text is None or not text.strip():
        return FIGURES
    out = []
    for part in text.split(","):
        part = part.strip().lower().removeprefix("fig").removeprefix(".").strip()
        if not part:
            continue
        try:
            number = int(part)
        except ValueError:
            raise ValueError(f"--only: {part!r} is not a figure number; expected a "
                             f"comma-separated list of {', '.join(map(str, FIGURES))}") from None
        if number not in FIGURES:
            raise ValueError(f"--only: no figure {number}; available: "
                             f"{', '.join(map(str, FIGURES))}")
        if number not in out:
            out.append(number)
    return tuple(sorted(out))


def _json_safe(obj: object) -> object:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj



def make_figures(params: ParameterSet, out_dir: str | os.PathLike, only: Iterable[int] = FIGURES,
                 quick: bool = False, jobs: int | None = None,
                 log: Callable[[str], None] | None = None) -> dict:
    """Write the PNGs of ``only`` and ``figures.json`` into ``out_dir``; return the notes."""
    t_start = time.perf_counter()
    only = tuple(sorted(set(only)))
    for number in only:
        if number not in PLANS:
            raise ValueError(f"no figure {number}; available: {', '.join(map(str, FIGURES))}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(2, os.cpu_count() or 1)) if jobs is None else max(1, int(jobs))
    settings = Settings.make(quick)
    say = log or (lambda _msg: None)
    base = GyroModel.from_parameters(params)
    ctx = Context(params=params, settings=settings, base=base)
    timing: dict = {}
    if any(n >= 20 for n in only):
        t0 = time.perf_counter()
        find_operating_point(ctx)
        timing["operating_point"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    all_tasks = {}
    for number in only:
        for key, task in PLANS[number][0](ctx).items():
            all_tasks[(number, key)] = task
    done, task_seconds = run_all(all_tasks, jobs)
    timing["tasks_wall"] = time.perf_counter() - t0
    timing["tasks_cpu"] = float(sum(task_seconds.values()))
    timing["task_seconds"] = {f"{n}:{k if isinstance(k, str) else '/'.join(map(str, k))}": v
                              for (n, k), v in task_seconds.items()}
    notes: dict = {"generator": "mrig-sim figures", "quick": quick, "jobs": jobs,
                   "method": {"continuation": CONTINUATION_NOTE,
                              "settle_s": [settings.settle_first, settings.settle_next],
                              "half_turns": settings.half_turns,
                              "max_window_s": settings.max_window,
                              "sample_dt_s": settings.sample_dt},
                   "figures": {}, "captions": {}, "files": {}}
    for number in only:
        t0 = time.perf_counter()
        results = {key: res for (n, key), res in done.items() if n == number}
        path = out / FILE_NAMES[number]
        notes["figures"][str(number)] = PLANS[number][1](ctx, results, path)
        notes["files"][str(number)] = FILE_NAMES[number]
        notes["captions"][str(number)] = PAPER_CAPTIONS[number]
        timing[f"draw_{number}"] = time.perf_counter() - t0
        say(f"Fig. {number}: {path}")
    c = base.coefficients
    notes["model"] = {"frequency_hz": c.omega / (2 * math.pi), "omega_rad_s": c.omega,
                      "eta": c.eta, "quality_factor": params["resonator.quality_factor"],
                      "electrostatic_per_V2": c.electrostatic,
                      "cubic_total_A8": c.cubic_total}
    notes["parameters"] = {k: v for k, v in params.as_dict().items()
                           if isinstance(v, (int, float, str, bool))}
    if ctx.operating_info is not None:
        notes["operating"] = ctx.operating_info
    timing["total"] = time.perf_counter() - t_start
    notes["timing_s"] = timing
    notes = _json_safe(notes)
    (out / NOTES_FILE).write_text(json.dumps(notes, indent=1, allow_nan=False) + "\n")
    say(f"notes: {out / NOTES_FILE} ({timing['total']:.1f} s)")
    return notes


def figure_notes(out_dir: str | os.PathLike) -> dict:
    """The key numbers of every figure written to ``out_dir`` (its ``figures.json``)."""
    return json.loads((Path(out_dir) / NOTES_FILE).read_text())
