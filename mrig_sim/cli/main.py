"""``mrig-sim``: command-line entry point (no ROS graph needed).

Subcommands: ``params``, ``modes``, ``coefficients``, ``simulate``; each has ``--help``.
Expected errors (bad parameters, files, profiles) print one line ``mrig-sim: error: ...``
and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mrig_sim import __version__
from mrig_sim.dynamics.errors import DynamicsError
from mrig_sim.params import ParameterError
from mrig_sim.resonator.errors import ResonatorError
from mrig_sim.sensor.errors import SensorError
from mrig_sim.sweep import command as sweep_command

from . import (
    allan_command,
    analysis_commands,
    balance_command,
    characterize_command,
    commands,
    figures_command,
)

EXPECTED_ERRORS = (ParameterError, ResonatorError, DynamicsError, SensorError, OSError,
                   ValueError)


def _add_parameter_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE",
                        help="ROS 2 params YAML ('mrig_gyro: ros__parameters: ...' or '/**'), "
                             "the same file the node takes with --params-file")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                        dest="assignments",
                        help="override one parameter (repeatable), e.g. "
                             "--set excitation.dc_voltage=12; 'mrig-sim params' lists names")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mrig-sim",
        description="Virtual MEMS rate-integrating gyroscope (annular disk resonator under "
                    "parametric excitation): resonator model, slow-flow simulation, analysis.")
    parser.add_argument("--version", action="version", version=f"mrig-sim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("params", help="list every parameter: name, unit, default, range",
                       description="List every parameter (YAML / ROS / --set name), with its "
                                   "SI unit, default and allowed range.")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table (README)")
    p.add_argument("--yaml", action="store_true",
                   help="print a complete ROS 2 params file (every parameter with its default, "
                        "unit and range as comments); config/default.yaml is this output")
    p.add_argument("--node-key", default="mrig_gyro", metavar="KEY",
                   help="with --yaml: the file's top key (default %(default)s; '/**' or "
                        "'/robot1/mrig_gyro' for a namespaced node)")
    p.set_defaults(func=commands.cmd_params)

    p = sub.add_parser("modes", help="eigenfrequency and mode-shape summary",
                       description="Solve the in-plane eigenproblem of the annular disk for the "
                                   "configured mode number and print the frequency, eta, Bryan "
                                   "factor, modal mass and the defect-split frequencies.")
    _add_parameter_options(p)
    p.add_argument("--json", action="store_true", help="print JSON (keys: frequency_hz, eta, "
                   "bryan_factor, modal_mass_kg, frequencies_hz, principal_axis_rad, ...)")
    p.set_defaults(func=commands.cmd_modes)

    p = sub.add_parser("coefficients", help="every dimensionless coefficient of the modal "
                                            "equations",
                       description="Print every coefficient of the dimensionless modal "
                                   "equations (tau = omega t) for the configured voltages, Q "
                                   "and defects, and the static electrostatic frequency shift.")
    _add_parameter_options(p)
    p.add_argument("--json", action="store_true", help="print JSON (key 'coefficients')")
    p.set_defaults(func=commands.cmd_coefficients)

    p = sub.add_parser("balance", help="electrode-group trims that cancel the split-induced "
                                       "drift at the operating point",
                       description="Newton on the Adler drift amplitude F of the pumped limit "
                                   "cycle (phase reduction) over the four group trims; prints "
                                   "the trims, F and the small-amplitude split before/after, "
                                   "and the trade-off against nulling the split instead "
                                   "(docs/model.md 7.3).")
    _add_parameter_options(p)
    p.add_argument("--json", action="store_true",
                   help="print JSON (keys trim_voltages, split_before_hz, split_after_hz, "
                        "drift_amplitude_before_rad_s, drift_amplitude_after_rad_s, "
                        "principal_axis_before_rad, ...)")
    p.add_argument("--identify", action="store_true",
                   help="identify the drift from the sensor's own readout (pattern angle and "
                        "quadrature of a replica probed at rest) and trim it as a device does "
                        "(docs/model.md 7.4); compared with the model's answer (JSON key "
                        "'identify')")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=balance_command.cmd_balance)

    p = sub.add_parser("simulate", help="run the gyro offline under a rate profile",
                       description="Integrate the averaged slow flow (or the full modal ODE) "
                                   "under a true-rate profile and print a summary. Compute "
                                   "budget: a run predicted to take more than 100x its "
                                   "simulated time warns on stderr; one predicted to take "
                                   "more than 1e5 s is refused (exit 2).",
                       epilog="Rate profiles: " + commands.PROFILE_HELP)
    _add_parameter_options(p)
    p.add_argument("--rate-profile", required=True, metavar="SPEC",
                   help="true base rate about +z, e.g. constant:0.5 or steps:0@0,1@1,-1@2")
    p.add_argument("--duration", required=True, type=float, metavar="SECONDS",
                   help="simulated time [s]")
    p.add_argument("--output-rate", type=float, default=None, metavar="HZ",
                   help="output sample rate [Hz] (default 1000; with --out the publish_rate "
                        "parameter, default 200, as the node)")
    p.add_argument("--model", choices=("averaged", "full"), default="averaged",
                   help="averaged slow flow (default) or the full fast modal ODE (very slow: "
                        "for validation over milliseconds)")
    p.add_argument("--csv", metavar="FILE", help="write t, true rate, a, m, b, n, theta, r, q, "
                                                  "estimated angle")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", metavar="BAGDIR",
                   help="write the run as a rosbag2 (MCAP) bag with the node's topics and "
                        "custom_data (must not exist); then print the bag summary")
    p.add_argument("--seed", type=int, metavar="N",
                   help="seed of the noise (same as --set seed=N)")
    p.add_argument("--change", metavar="T:NAME=VALUE", action="append", default=[],
                   help="with --out: change a parameter at simulated time T [s] while running "
                        "(recorded as a ParameterEvent, as on the node); repeatable")
    p.set_defaults(func=commands.cmd_simulate)
    for module in (figures_command, analysis_commands, allan_command, characterize_command,
                   sweep_command):
        module.register(sub, _add_parameter_options)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except EXPECTED_ERRORS as exc:
        print(f"mrig-sim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mrig-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
