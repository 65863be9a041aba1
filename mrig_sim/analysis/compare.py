"""Bag-to-bag regression comparison (``mrig-sim compare BAG REFERENCE``).

Two rules, chosen from the bags' ``custom_data`` ``mrig_sim_source`` (``--mode`` overrides):

**Sample-exact** (both bags from ``mrig-sim simulate``: deterministic, same stamps).  Topic by
topic (same names, types and message counts), message by message (same log times), field by
field (every leaf of the message: ``imu:angular_velocity.z``, ``resonator/orbit``'s
``vector.x``, ``/diagnostics:status[0].values[eta]``, ...).  Integers (stamps, levels), bools
and text must be equal; floats pass when ``|value - reference| <= atol + rtol |reference|``,
numbers written as text (diagnostic values, 9 significant digits) with
``rtol >= TEXT_RTOL``.  Default float tolerances :data:`DEFAULT_RTOL` / :data:`DEFAULT_ATOL`
(1e-9 / 1e-12: far below any physical change -- a 1 % voltage change moves the outputs by
1e-4..1e-2 relative -- and above the last-bit differences another BLAS or CPU can give);
``--rtol 0 --atol 0`` demands bit equality.  Whether every payload is byte-identical is
reported too.

**Statistical** (a bag recorded by the node, ``mrig_sim_source: node``: its samples come at
jittered wall-clock instants, so no two runs share a stamp).  Both bags are analysed
(:mod:`mrig_sim.analysis.analyze`, same settle fraction) over their common span (time from
each bag's first sample, up to the shorter duration); the constant-rate segments are matched
in order and must have the same true rates (else the inputs differ: regression).  For each
matched segment the statistics :data:`STATISTICS` are compared:

    |S - S_ref| <= atol_S + rtol_S |S_ref| + J_S + N_S

``atol_S`` / ``rtol_S`` are the defaults in :data:`STATISTICS` (integration-step differences:
the node's RK4 steps follow its timer, the batch's the output grid), and ``J_S`` is the
**jitter allowance**: the largest change of ``S`` in either bag when the fit window's start is
moved by +/- delta and the segment's end by -delta, with delta = the largest sample interval
of the two bags (the node's timer jitter plus the unknown phase of its samples relative to the
steps).  For the ideal disk J is ~0 and the rates must agree to ~1e-6 relative; where the
output varies inside a segment (start-up, defect lock-in) J grows with that variation.
``N_S`` is the **noise allowance** for the statistics read from the Imu, which carries the
seeded white rate noise (``noise.angle_random_walk`` = N, the larger of the two bags): the
node draws its noise per timer step, so its realisation differs from the batch's even with
the same seed; two independent realisations differ by sqrt(2) N / sqrt(T) in a mean rate over
a window of T seconds and by sqrt(2) N sqrt(t) in an angle at time t.  ``N_S`` is
:data:`NOISE_SIGMAS` (4) times that for ``rate_output_mean_rad_s`` and ``angle_error_rad``,
0 for the others (they come from the noise-free resonator state).

Both rules also compare the recorded model parameters (``custom_data`` ``parameters``: every
model parameter, plus ``publish_rate`` and ``rate_input.profile`` in the exact mode): a
difference is a regression unless ``--ignore-parameters``.  ``--rtol`` / ``--atol`` take a
number (all fields / statistics) or ``PATTERN=VALUE`` for some of them (repeatable; later
wins): PATTERN is an ``fnmatch`` pattern matched against ``TOPIC:FIELD`` when it contains
``:`` (e.g. ``'*/orbit:vector.*=1e-6'``), else against FIELD alone or the statistic name
(``angle_error_rad=1e-5``).

Exit status of the command: 0 no regression, 1 regression, 2 error.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrig_sim.params import CORE_NAMES

from .bagdata import BagError, read_bag, resolve_bag_path

DEFAULT_RTOL = 1e-9
DEFAULT_ATOL = 1e-12
TEXT_RTOL = 2e-8          # 9 significant digits in diagnostics: a last-digit flip
#: statistical mode: name -> (rtol, atol, unit)
STATISTICS = {
    "rate_output_mean_rad_s": (1e-6, 1e-9, "rad/s"),
    "measured_precession_rate_rad_s": (1e-6, 1e-9, "rad/s"),
    "angle_error_rad": (0.0, 1e-5, "rad"),
    "energy_mean": (1e-6, 1e-9, "gap^2"),
    "quadrature_mean": (1e-6, 1e-9, "gap"),
}
#: noise allowance of the statistical rule, in standard deviations
NOISE_SIGMAS = 4.0
#: parameters compared besides the model parameters (exact mode)
EXTRA_PARAMETERS = ("publish_rate", "rate_input.profile")
_SKIP = "__msgtype__"


# -- tolerances --------------------------------------------------------------------------------
@dataclass
class Tolerances:
    """Global and per-pattern rtol / atol (see the module docstring)."""

    rtol: float | None = None
    atol: float | None = None
    rtol_rules: tuple[tuple[str, float], ...] = ()
    atol_rules: tuple[tuple[str, float], ...] = ()

    @classmethod
    def parse(cls, rtol: Sequence[str] = (), atol: Sequence[str] = ()) -> Tolerances:
        tol = cls()
        for attr, items in (("rtol", rtol), ("atol", atol)):
            rules = []
            for item in items:
                pattern, sep, text = str(item).rpartition("=")
                value = _nonneg(text, f"--{attr} {item!r}")
                if sep:
                    if not pattern:
                        raise ValueError(f"--{attr} {item!r}: empty pattern")
                    rules.append((pattern, value))
                else:
                    setattr(tol, attr, value)
            setattr(tol, f"{attr}_rules", tuple(rules))
        return tol

    def lookup(self, kind: str, topic: str, fld: str, default: float) -> float:
        value = getattr(self, kind)
        value = default if value is None else value
        full = f"{topic}:{fld}"
        for pattern, v in getattr(self, f"{kind}_rules"):
            target = full if ":" in pattern else fld
            if fnmatch.fnmatchcase(target, pattern):
                value = v
        return value


def _nonneg(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{what}: must be a finite number >= 0")
    return value


# -- flattening messages -----------------------------------------------------------------------
def flatten(msg, prefix: str = "", out: dict | None = None) -> dict[str, object]:
    """Leaves of a rosbags message: ``{'header.stamp.sec': 1, 'vector.x': 0.5, ...}``.

    Lists of key/value or named items are indexed by key/name
    (``status[0].values[eta].value`` -> ``status[0].values[eta]``)."""
    out = {} if out is None else out
    if dataclasses.is_dataclass(msg):
        for f in dataclasses.fields(msg):
            name = f.name
            if name == _SKIP or name.isupper():
                continue
            flatten(getattr(msg, name), f"{prefix}.{name}" if prefix else name, out)
    elif isinstance(msg, np.ndarray):
        for i, v in enumerate(msg.tolist()):
            out[f"{prefix}[{i}]"] = v
    elif isinstance(msg, (list, tuple)):
        for i, item in enumerate(msg):
            if dataclasses.is_dataclass(item) and hasattr(item, "key") and hasattr(item, "value"):
                out[f"{prefix}[{item.key}]"] = item.value
            elif dataclasses.is_dataclass(item) and hasattr(item, "name"):
                flatten(item, f"{prefix}[{item.name}]", out)
            else:
                flatten(item, f"{prefix}[{i}]", out)
    else:
        out[prefix] = msg.item() if isinstance(msg, np.generic) else msg
    return out


def _number(v) -> float | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return None
    return None


# -- reading -----------------------------------------------------------------------------------
@dataclass
class RawTopic:
    msgtype: str
    times: list[int]
    raw: list[bytes]
    messages: list[dict]


def read_raw(path) -> tuple[dict[str, str], dict[str, RawTopic]]:
    """custom_data and every topic's messages (log time, bytes, flattened fields)."""
    from .bagdata import _custom_data, _open  # noqa: PLC0415

    bag_dir = resolve_bag_path(path)
    reader = _open(bag_dir)
    try:
        custom = _custom_data(reader)
        topics = {c.topic: RawTopic(c.msgtype, [], [], []) for c in reader.connections}
        for conn, ts, raw in reader.messages():
            t = topics[conn.topic]
            t.times.append(int(ts))
            t.raw.append(bytes(raw))
            try:
                t.messages.append(flatten(reader.deserialize(raw, conn.msgtype)))
            except Exception as exc:  # noqa: BLE001
                raise BagError(f"bag {str(bag_dir)!r}: a {conn.topic} message cannot be "
                               f"decoded ({exc})") from None
    finally:
        reader.close()
    return custom, topics


# -- parameters --------------------------------------------------------------------------------
def _params(custom: dict[str, str]) -> dict:
    try:
        values = json.loads(custom.get("parameters", "{}"))
    except json.JSONDecodeError:
        values = {}
    return values if isinstance(values, dict) else {}


def parameter_differences(custom: dict, ref_custom: dict, extra: Sequence[str]) -> list[dict]:
    a, b = _params(custom), _params(ref_custom)
    names = sorted((set(a) | set(b)) & (set(CORE_NAMES) | set(extra)))
    return [{"name": n, "value": a.get(n), "reference": b.get(n)} for n in names
            if a.get(n) != b.get(n)]


# -- exact mode --------------------------------------------------------------------------------
def _field_report(topic, fld, idx, times, vals, refs, rtol, atol, exact):
    """Violations of one field: None or a dict with count, first, worst."""
    bad, worst, worst_ratio = [], None, -1.0
    for i, v, r in zip(idx, vals, refs, strict=True):
        if v == r:
            continue
        nv, nr = _number(v), _number(r)
        if not exact and nv is not None and nr is not None:
            rt = max(rtol, TEXT_RTOL) if isinstance(v, str) else rtol
            diff = abs(nv - nr)
            if math.isnan(nv) and math.isnan(nr):
                continue
            limit = atol + rt * abs(nr)
            if diff <= limit:
                continue
            ratio = diff / limit if limit > 0 else math.inf
        else:
            diff, ratio = None, math.inf
        entry = {"index": int(i), "time_s": times[i] / 1e9, "value": v, "reference": r,
                 "difference": diff}
        bad.append(entry)
        if ratio > worst_ratio:
            worst, worst_ratio = entry, ratio
    if not bad:
        return None
    return {"topic": topic, "field": fld, "count": len(bad), "first": bad[0], "worst": worst,
            "worst_ratio": worst_ratio if math.isfinite(worst_ratio) else None,
            "rtol": rtol, "atol": atol}


def compare_exact(bag, reference, tol: Tolerances, ignore_parameters: bool = False) -> dict:
    custom, topics = read_raw(bag)
    ref_custom, ref_topics = read_raw(reference)
    problems, diffs, per_topic = [], [], {}
    identical = True
    for name in sorted(set(topics) | set(ref_topics)):
        a, b = topics.get(name), ref_topics.get(name)
        if a is None or b is None:
            problems.append(f"topic {name} only in the {'reference' if a is None else 'bag'}")
            identical = False
            continue
        info = {"type": a.msgtype, "count": len(a.times), "reference_count": len(b.times)}
        per_topic[name] = info
        if a.msgtype != b.msgtype:
            problems.append(f"topic {name}: type {a.msgtype} vs {b.msgtype} in the reference")
            identical = False
            continue
        n = min(len(a.times), len(b.times))
        if len(a.times) != len(b.times):
            problems.append(f"topic {name}: {len(a.times)} messages vs {len(b.times)} in the "
                            f"reference (first {n} compared)")
            identical = False
        same_raw = all(x == y for x, y in zip(a.raw[:n], b.raw[:n], strict=True))
        identical &= same_raw
        info["bit_identical"] = same_raw and len(a.times) == len(b.times)
        fields_checked = 0
        if not same_raw or a.times[:n] != b.times[:n]:
            idx = range(n)
            lt = _field_report(name, "(log time)", idx, a.times, a.times[:n], b.times[:n],
                               0.0, 0.0, True)
            if lt:
                diffs.append(lt)
            keys = list(dict.fromkeys(k for m in a.messages[:n] + b.messages[:n] for k in m))
            for k in keys:
                vals = [m.get(k) for m in a.messages[:n]]
                refs = [m.get(k) for m in b.messages[:n]]
                fields_checked += 1
                exact = all(isinstance(v, (int, bool)) and isinstance(r, (int, bool))
                            for v, r in zip(vals, refs, strict=True)
                            if v is not None and r is not None)
                rep = _field_report(name, k, idx, a.times, vals, refs,
                                    tol.lookup("rtol", name, k, DEFAULT_RTOL),
                                    tol.lookup("atol", name, k, DEFAULT_ATOL), exact)
                if rep:
                    diffs.append(rep)
        info["fields_compared"] = fields_checked
        info["failed_fields"] = sum(1 for d in diffs if d["topic"] == name)
    params = parameter_differences(custom, ref_custom, EXTRA_PARAMETERS)
    meta = _metadata_differences(custom, ref_custom)
    first = min(diffs, key=lambda d: (d["first"]["time_s"], d["topic"]), default=None)
    worst = max(diffs, key=lambda d: d["worst_ratio"] if d["worst_ratio"] is not None
                else math.inf, default=None)
    passed = not problems and not diffs and (ignore_parameters or not params)
    return {"mode": "exact", "bag": str(resolve_bag_path(bag)),
            "reference": str(resolve_bag_path(reference)), "passed": passed,
            "bit_identical": identical, "problems": problems, "parameters": params,
            "metadata": meta, "topics": per_topic, "differences": diffs,
            "first_difference": first, "worst_difference": worst}


def _metadata_differences(custom: dict, ref: dict) -> list[dict]:
    keys = ("mrig_sim_source", "rate_profile", "duration", "output_rate", "seed",
            "initial_state", "package_version")
    return [{"key": k, "value": custom.get(k), "reference": ref.get(k)} for k in keys
            if custom.get(k) != ref.get(k)]


# -- statistical mode --------------------------------------------------------------------------
def _stats(data, analysis, seg_index: int, start_shift: float, end_shift: float) -> dict:
    """The STATISTICS of one segment with the fit window start moved by ``start_shift`` and
    the segment end by ``end_shift`` [s]."""
    from .analyze import segment_stats  # noqa: PLC0415

    seg = analysis.segments[seg_index]
    win = analysis.windows[seg_index]
    t = data.t
    lo = t[win[0]] + start_shift
    end = seg.end + end_shift
    idx = np.arange(seg.first, seg.last + 1)
    sel = idx[(t[idx] >= lo - 1e-12) & (t[idx] <= end + 1e-12)]
    if len(sel) < 3:
        sel = win
    seg2 = dataclasses.replace(seg, last=int(sel[-1]), end=float(t[sel[-1]]))
    from .analyze import epochs  # noqa: PLC0415

    eps = epochs(data)
    row = segment_stats(data, seg2, sel, analysis.models[seg.epoch], analysis.true_angle,
                        eps[seg.epoch].values)
    return {k: row[k] for k in STATISTICS}


def compare_statistical(bag, reference, tol: Tolerances, ignore_parameters: bool = False,
                        settle: float | None = None) -> dict:
    from .analyze import SETTLE_FRACTION, ModelCache, analyze  # noqa: PLC0415

    settle = SETTLE_FRACTION if settle is None else settle
    a_data, b_data = read_bag(bag), read_bag(reference)
    t_max = min(a_data.duration, b_data.duration)
    cache = ModelCache()
    a = analyze(a_data, settle, t_max=t_max, cache=cache)
    b = analyze(b_data, settle, t_max=t_max, cache=cache)
    delta = max(a.data.max_interval, b.data.max_interval)
    problems = []
    for an, which in ((a, "bag"), (b, "reference")):
        for c in an.report["summary"]["clamped_intervals"]:
            problems.append(f"{which}: the node's clock jumped {c['interval_s'] * 1e3:.0f} ms "
                            f"at t = {c['t_s']:.3f} s (> time.max_jump): it integrated only "
                            f"the last {an.data.max_jump:g} s of it (overloaded machine?), so "
                            f"its output is not the model's")
    sa, sb = a.report["segments"], b.report["segments"]
    if len(sa) != len(sb):
        problems.append(f"{len(sa)} constant-rate segments vs {len(sb)} in the reference "
                        f"(over the common {t_max:.3f} s)")
    arw = max(_arw(a.data.parameters), _arw(b.data.parameters))
    rows = []
    for i in range(min(len(sa), len(sb))):
        ra, rb = sa[i], sb[i]
        if not math.isclose(ra["true_rate_rad_s"], rb["true_rate_rad_s"], rel_tol=1e-12,
                            abs_tol=1e-12):
            problems.append(f"segment {i}: true rate {ra['true_rate_rad_s']:g} vs "
                            f"{rb['true_rate_rad_s']:g} rad/s in the reference (different "
                            f"input)")
            continue
        jitter = dict.fromkeys(STATISTICS, 0.0)
        for data, an, row in ((a.data, a, ra), (b.data, b, rb)):
            for shifts in ((delta, 0.0), (-delta, 0.0), (0.0, -delta)):
                shifted = _stats(data, an, i, *shifts)
                for k in STATISTICS:
                    jitter[k] = max(jitter[k], abs(shifted[k] - row[k]))
        window = max(rb["t_end"] - rb["fit_t_start"], 1e-9)
        noise = dict.fromkeys(STATISTICS, 0.0)
        noise["rate_output_mean_rad_s"] = NOISE_SIGMAS * math.sqrt(2.0) * arw / math.sqrt(window)
        noise["angle_error_rad"] = NOISE_SIGMAS * math.sqrt(2.0) * arw * math.sqrt(
            max(rb["t_end"], 0.0))
        stats = {}
        ok_all = True
        for k, (rtol0, atol0, unit) in STATISTICS.items():
            rtol = tol.lookup("rtol", "", k, rtol0)
            atol = tol.lookup("atol", "", k, atol0)
            v, r = ra[k], rb[k]
            limit = atol + rtol * abs(r) + jitter[k] + noise[k]
            diff = abs(v - r)
            ok = diff <= limit
            ok_all &= ok
            stats[k] = {"value": v, "reference": r, "difference": diff, "tolerance": limit,
                        "jitter": jitter[k], "noise": noise[k], "unit": unit, "ok": ok}
        rows.append({"index": i, "t_start": rb["t_start"], "t_end": rb["t_end"],
                     "true_rate_rad_s": rb["true_rate_rad_s"], "ok": ok_all, "statistics": stats})
    params = parameter_differences(a.data.custom, b.data.custom, ())
    failed = [(r["index"], k, s) for r in rows for k, s in r["statistics"].items() if not s["ok"]]
    first = failed[0] if failed else None
    worst = max(failed, key=lambda f: f[2]["difference"] / f[2]["tolerance"]
                if f[2]["tolerance"] > 0 else math.inf, default=None)

    def brief(f):
        return None if f is None else {"segment": f[0], "statistic": f[1], **f[2]}

    passed = not problems and not failed and (ignore_parameters or not params)
    return {"mode": "statistical", "bag": str(a.data.path), "reference": str(b.data.path),
            "passed": passed, "sources": [a.data.source, b.data.source],
            "common_span_s": t_max, "delta_s": delta, "settle_fraction": settle,
            "problems": problems, "parameters": params, "segments": rows,
            "first_difference": brief(first), "worst_difference": brief(worst)}


def _arw(params: dict) -> float:
    try:
        return float(params.get("noise.angle_random_walk", 0.0))
    except (TypeError, ValueError):
        return 0.0


# -- entry ---------------------------------------------------------------------------------------
def bag_source(path) -> str:
    from .bagdata import _custom_data, _open  # noqa: PLC0415

    reader = _open(resolve_bag_path(path))
    try:
        return _custom_data(reader).get("mrig_sim_source", "unknown")
    finally:
        reader.close()


def compare_bags(bag, reference, mode: str = "auto", tol: Tolerances | None = None,
                 ignore_parameters: bool = False, settle: float | None = None) -> dict:
    """Compare ``bag`` with ``reference`` (see the module docstring); returns the report."""
    tol = tol or Tolerances()
    if mode == "auto":
        sources = {bag_source(bag), bag_source(reference)}
        mode = "exact" if sources == {"simulate"} else "statistical"
    if mode == "exact":
        return compare_exact(bag, reference, tol, ignore_parameters)
    if mode == "statistical":
        return compare_statistical(bag, reference, tol, ignore_parameters, settle)
    raise ValueError(f"--mode must be auto, exact or statistical, got {mode!r}")


def _v(x) -> str:
    if isinstance(x, float):
        return f"{x:.10g}"
    return repr(x)


def format_report(rep: dict) -> str:
    lines = [f"compare {rep['bag']}\n   with {rep['reference']}: {rep['mode']} comparison"]
    for p in rep["problems"]:
        lines.append(f"  ! {p}")
    for p in rep["parameters"]:
        lines.append(f"  parameter {p['name']}: {_v(p['value'])} vs {_v(p['reference'])} "
                     f"in the reference")
    if rep["mode"] == "exact":
        n_id = sum(1 for t in rep["topics"].values() if t.get("bit_identical"))
        lines.append(f"  {len(rep['topics'])} topics, {n_id} with byte-identical payloads; "
                     f"{len(rep['differences'])} fields outside tolerance")
        for d in sorted(rep["differences"], key=lambda d: d["first"]["time_s"])[:20]:
            f, w = d["first"], d["worst"]
            lines.append(f"  {d['topic']}:{d['field']}: {d['count']} samples differ; first at "
                         f"t = {f['time_s']:.6f} s ({_v(f['value'])} vs {_v(f['reference'])}),"
                         f" worst at t = {w['time_s']:.6f} s ({_v(w['value'])} vs "
                         f"{_v(w['reference'])})")
        if len(rep["differences"]) > 20:
            lines.append(f"  ... {len(rep['differences']) - 20} more fields (see --json)")
    else:
        lines.append(f"  common span {rep['common_span_s']:.3f} s, timing allowance delta = "
                     f"{rep['delta_s'] * 1e3:.3f} ms, {len(rep['segments'])} segments")
        for r in rep["segments"]:
            bad = [k for k, s in r["statistics"].items() if not s["ok"]]
            lines.append(f"  segment {r['index']} ({r['t_start']:.2f}-{r['t_end']:.2f} s, "
                         f"{r['true_rate_rad_s']:g} rad/s): "
                         + ("ok" if not bad else "differs in " + ", ".join(bad)))
            for k in bad:
                s = r["statistics"][k]
                lines.append(f"      {k}: {_v(s['value'])} vs {_v(s['reference'])} "
                             f"(|diff| {s['difference']:.3g} > tolerance {s['tolerance']:.3g} "
                             f"{s['unit']})")
    lines.append("  PASS: no regression" if rep["passed"] else "  REGRESSION")
    return "\n".join(lines)
