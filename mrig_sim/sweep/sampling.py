"""Distributions of the ``vary`` section and the per-run random streams.

Every run ``i`` of a sweep with root seed ``s`` owns ``SeedSequence(s, spawn_key=(i,))``,
which is exactly ``SeedSequence(s).spawn(runs)[i]`` (numpy's spawning).  That child is split
again into two streams: one draws the sampled parameters (in the SPEC's ``vary`` order), the
other gives the integer noise seed of the run (the ``seed`` parameter of the core).  A third
child, ``SeedSequence(s, spawn_key=(i, 2))`` (the next spawn of the run's child: adding it left
the first two, and so every earlier result, unchanged), draws the per-group trim error of a
balanced run (``protocol.trim_error_v``).  A run's numbers therefore depend only on ``(s, i)``:
never on chunking, worker count or order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mrig_sim.params import ParameterError, validate_value
from mrig_sim.params.schema import ParameterSpec

from .errors import SweepSpecError

#: accepted keys of each distribution (besides ``dist``)
DIST_KEYS: dict[str, tuple[str, ...]] = {
    "normal": ("mean", "std"),
    "uniform": ("low", "high"),
    "lognormal": ("mean", "sigma"),       # of the underlying normal, as numpy's lognormal
    "choice": ("values", "p"),
}
#: largest noise seed (the schema's ``seed`` range is [0, 2**31 - 1])
MAX_NOISE_SEED = 2**31 - 1


@dataclass(frozen=True)
class Distribution:
    """One sampled parameter: ``kind`` and its arguments (choice: ``values`` and ``p``)."""

    kind: str
    args: tuple[float, ...] = ()
    values: tuple[object, ...] = ()
    p: tuple[float, ...] | None = None

    def sample(self, rng: np.random.Generator) -> object:
        """One value (a float, or one of ``values`` for ``choice``)."""
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "lognormal":
            return float(rng.lognormal(self.args[0], self.args[1]))
        idx = int(rng.choice(len(self.values), p=None if self.p is None else list(self.p)))
        return self.values[idx]

    def as_dict(self) -> dict:
        if self.kind == "choice":
            return {"dist": "choice", "values": list(self.values),
                    "p": None if self.p is None else list(self.p)}
        return {"dist": self.kind, **dict(zip(DIST_KEYS[self.kind], self.args, strict=True))}


def _number(where: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepSpecError(f"{where}.{key}: expected a finite number, got {value!r}")
    return float(value)


def parse_distribution(where: str, spec: ParameterSpec, tree: object) -> Distribution:
    """Validate ``{dist: KIND, ...}`` for the parameter ``spec``; ``where`` names it in errors."""
    if not isinstance(tree, Mapping) or "dist" not in tree:
        raise SweepSpecError(f"{where}: expected a mapping {{dist: KIND, ...}} with KIND one of "
                             + ", ".join(DIST_KEYS))
    kind = tree["dist"]
    if kind not in DIST_KEYS:
        raise SweepSpecError(f"{where}.dist: unknown distribution {kind!r}; expected one of "
                             + ", ".join(DIST_KEYS))
    keys = DIST_KEYS[kind]
    extra = [k for k in tree if k != "dist" and k not in keys]
    if extra:
        raise SweepSpecError(f"{where}.{extra[0]}: not an argument of dist {kind}; expected "
                             + ", ".join(keys))
    if kind == "choice":
        return _parse_choice(where, spec, tree)
    if spec.kind != "float":
        raise SweepSpecError(f"{where}.dist: {kind} draws floats but {spec.name} is a "
                             f"{spec.kind}; use dist: choice")
    missing = [k for k in keys if k not in tree]
    if missing:
        raise SweepSpecError(f"{where}.{missing[0]}: missing (dist {kind} needs "
                             + ", ".join(keys) + ")")
    a, b = (_number(where, k, tree[k]) for k in keys)
    if kind == "normal" and b < 0:
        raise SweepSpecError(f"{where}.std: {b:g} is negative; expected >= 0")
    if kind == "lognormal" and b < 0:
        raise SweepSpecError(f"{where}.sigma: {b:g} is negative; expected >= 0")
    if kind == "uniform" and not a < b:
        raise SweepSpecError(f"{where}: uniform needs low < high, got low {a:g}, high {b:g}")
    return Distribution(kind, (a, b))


def _parse_choice(where: str, spec: ParameterSpec, tree: Mapping) -> Distribution:
    values = tree.get("values")
    if not isinstance(values, list) or not values:
        raise SweepSpecError(f"{where}.values: expected a non-empty list of {spec.name} values")
    checked = []
    for v in values:
        try:
            checked.append(validate_value(spec, v))
        except ParameterError as exc:
            raise SweepSpecError(f"{where}.values: {exc}") from None
    p = tree.get("p")
    if p is not None:
        if not isinstance(p, list) or len(p) != len(values):
            raise SweepSpecError(f"{where}.p: expected a list of {len(values)} probabilities")
        probs = [_number(where, "p", x) for x in p]
        if any(x < 0 for x in probs) or abs(sum(probs) - 1.0) > 1e-9:
            raise SweepSpecError(f"{where}.p: probabilities must be >= 0 and sum to 1, got {p}")
        p = tuple(probs)
    return Distribution("choice", (), tuple(checked), p)


def run_seed_sequence(root_seed: int, run: int) -> np.random.SeedSequence:
    """The SeedSequence of run ``run``: ``SeedSequence(root_seed).spawn(run + 1)[run]``."""
    return np.random.SeedSequence(root_seed, spawn_key=(run,))


def sample_run(root_seed: int, run: int,
               vary: tuple[tuple[str, Distribution], ...]) -> tuple[dict[str, object], int]:
    """The sampled parameters of run ``run`` and its noise seed (see the module docstring)."""
    sampling, noise = run_seed_sequence(root_seed, run).spawn(2)
    rng = np.random.default_rng(sampling)
    values = {name: dist.sample(rng) for name, dist in vary}
    noise_seed = int(noise.generate_state(1, dtype=np.uint32)[0]) & MAX_NOISE_SEED
    return values, noise_seed


#: the spawn index (under the run's SeedSequence) of the trim-error stream
TRIM_ERROR_STREAM = 2


def trim_error(root_seed: int, run: int, half_width_v: float) -> tuple[float, float, float, float]:
    """Per-group trim error [V] of run ``run``: four independent draws from U[-X, X], X =
    ``half_width_v`` (a DAC of finite resolution or a drifting reference: bounded, every
    value in the band equally likely); zeros when X = 0.  Drawn from the run's own third
    SeedSequence child, so it does not depend on chunking or workers either."""
    if half_width_v == 0.0:
        return (0.0, 0.0, 0.0, 0.0)
    seq = np.random.SeedSequence(root_seed, spawn_key=(run, TRIM_ERROR_STREAM))
    e = np.random.default_rng(seq).uniform(-half_width_v, half_width_v, size=4)
    return (float(e[0]), float(e[1]), float(e[2]), float(e[3]))
