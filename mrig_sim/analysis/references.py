"""The reference bags of the regression suite (``test/data/``) and how to regenerate them.

Each reference is one ``mrig-sim simulate ... --out test/data/<name>`` command (short runs at a
low output rate: a few kilobytes each).  ``test/test_regression.py`` regenerates every one in a
temporary directory and runs ``mrig-sim compare`` against the committed bag; after an
*intentional* model change run ``mrig-sim regen-references`` (default ``--out test/data``),
review ``git diff --stat test/data`` and the compare output, and commit the new bags.
``test/data/README.md`` is written from this table by the same command.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

#: runs one ``mrig-sim`` command line (the CLI's ``main``; passed in by the caller so that
#: this module does not import the CLI, which imports the analysis package)
Runner = Callable[[Sequence[str]], int]


@dataclass(frozen=True)
class Reference:
    name: str
    description: str
    args: tuple[str, ...]          # mrig-sim simulate arguments (without --out)

    def command(self, out: str | Path) -> list[str]:
        return ["simulate", *self.args, "--out", str(out), "--quiet", "--json"]

    def shell(self, out: str = "test/data") -> str:
        return "mrig-sim " + " ".join(self.command(f"{out}/{self.name}")[:-1])


#: the references are the deterministic model plus, in ``steps``, the seeded datasheet ARW:
#: the physical noise sources (thermomechanical, readout chain) are off in every one
NOISE_OFF = ("--set", "noise.thermomechanical=false", "--set", "noise.readout=false")

REFERENCES: tuple[Reference, ...] = (
    Reference("steps", "ideal disk; rate steps through zero and both signs; seeded angle "
                       "random walk 1e-4 rad/s^0.5 (checks the seeded noise too)",
              ("--rate-profile", "steps:0@0,2@0.4,-3@0.8,0@1.2", "--duration", "1.6",
               "--output-rate", "25", "--set", "noise.angle_random_walk=1e-4", "--seed", "7", *NOISE_OFF)),
    Reference("defects", "density (1e-6 at 0.3 rad) and stiffness (5e-7 at 1.1 rad) defects "
                         "at 30 rad/s: split pair, quadrature, defect drift",
              ("--rate-profile", "constant:30", "--duration", "1.0", "--output-rate", "25",
               "--set", "defects.density_amplitude=1e-6", "--set", "defects.density_angle=0.3",
               "--set", "defects.stiffness_amplitude=5e-7",
               "--set", "defects.stiffness_angle=1.1", *NOISE_OFF)),
    Reference("threshold", "near the pump threshold: dW = 1.8 V (starting voltage 1.733 V at "
                           "W = 10 V), slow growth from 0.05 of the gap, 1 rad/s",
              ("--rate-profile", "constant:1", "--duration", "1.0", "--output-rate", "25",
               "--set", "excitation.ac_voltage=1.8", *NOISE_OFF)),
)


def write_reference(ref: Reference, out_dir: str | Path, run: Runner) -> Path:
    """Run one reference command with ``run`` (``mrig_sim.cli.main.main``) into
    ``out_dir/<name>`` (must not exist)."""
    target = Path(out_dir) / ref.name
    with contextlib.redirect_stdout(io.StringIO()):
        rc = run(ref.command(target))
    if rc != 0:
        raise RuntimeError(f"reference {ref.name}: mrig-sim simulate exited with {rc}")
    return target


def readme_text(out: str = "test/data") -> str:
    lines = [
        "# Reference bags of the regression suite",
        "",
        "Written by `mrig-sim regen-references` from `mrig_sim/analysis/references.py` (do not "
        "edit by hand).",
        "`test/test_regression.py` regenerates each bag in a temporary directory and runs "
        "`mrig-sim compare NEW test/data/<name>` (sample-exact: both are batch bags); exit 1 "
        "means the model's output moved.",
        "",
        "After an intentional model change: `mrig-sim regen-references` (or `--out DIR`), "
        "review `mrig-sim compare` of old against new, commit the bags.",
        "",
        "| bag | what it covers | command |",
        "|---|---|---|",
    ]
    for ref in REFERENCES:
        lines.append(f"| `{ref.name}/` | {ref.description} | `{ref.shell(out)}` |")
    return "\n".join(lines) + "\n"


def regenerate(out_dir: str | Path, run: Runner,
               names: list[str] | None = None) -> list[Path]:
    """Rewrite the reference bags (and README.md) in ``out_dir``; returns the bag paths.

    Each bag is written to a temporary directory first and then replaces the old one, so an
    error leaves the old references in place."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chosen = [r for r in REFERENCES if names is None or r.name in names]
    unknown = set(names or ()) - {r.name for r in REFERENCES}
    if unknown:
        raise ValueError(f"unknown reference(s) {', '.join(sorted(unknown))}; known: "
                         f"{', '.join(r.name for r in REFERENCES)}")
    written = []
    with tempfile.TemporaryDirectory(dir=out, prefix=".regen-") as tmp:
        fresh = [write_reference(ref, tmp, run) for ref in chosen]
        for ref, path in zip(chosen, fresh, strict=True):
            target = out / ref.name
            if target.exists():
                if not (target / "metadata.yaml").exists():
                    raise ValueError(f"{target} exists and is not a bag; not replacing it")
                shutil.rmtree(target)
            path.rename(target)
            written.append(target)
    (out / "README.md").write_text(readme_text(_display(out)))
    return written


def _display(out: Path) -> str:
    try:
        return str(out.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(out)
