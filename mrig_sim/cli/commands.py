"""Implementations of the ``mrig-sim`` subcommands (argument parsing lives in main.py)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from mrig_sim.params import ALL_SPECS, ParameterSet, build_parameters
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import coefficients_for
from mrig_sim.sensor.profiles import SPEC_HELP, parse_profile

PROFILE_HELP = SPEC_HELP

#: paper labels of the named coefficients (eq. 2.19/2.20; ideal disk, equal electrode groups)
PAPER_LABELS = {
    "mass_defect_cc": "A1", "mass_defect_cs": "A2", "damping": "A3",
    "gyroscopic_per_rad_s": "A4 / Omega", "static_electrostatic": "(1 + sigma2)^2 - 1",
    "pump_lambda": "A16", "pump_2lambda": "A17", "cubic_electrostatic": "A8e",
    "cubic_pump_lambda": "A5", "cubic_pump_2lambda": "A6", "cubic_geometric": "A8g",
    "cubic_total": "A8", "detuning": "sigma1",
}


def _params(args: argparse.Namespace) -> ParameterSet:
    return build_parameters(args.config, args.assignments)


def _print_json(obj: object) -> None:
    print(json.dumps(obj, indent=2, sort_keys=False, default=_json_default, allow_nan=True))


def _json_default(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def cmd_params(args: argparse.Namespace) -> int:
    rows = [{"name": s.name, "type": s.kind, "default": s.default, "unit": s.unit,
             "range": s.range_text(), "description": s.description, "group": s.group}
            for s in ALL_SPECS]
    if args.json:
        _print_json(rows)
        return 0
    if args.markdown:
        print(markdown_parameter_table())
        return 0
    if args.yaml:
        from mrig_sim.params.params_file import params_yaml  # noqa: PLC0415

        sys.stdout.write(params_yaml(node_key=args.node_key))
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['default']!s:<14} {r['unit']:<7} {r['range']:<26} "
              f"{r['description']}")
    return 0


def markdown_parameter_table() -> str:
    """Every parameter as a Markdown table (the README's table is this output)."""
    lines = ["| name | default | unit | range | live | description |",
             "|---|---|---|---|---|---|"]
    live = {"structure": "re-solve", "tuning": "next step", "run": "next step / reset",
            "node": "yes"}
    for s in ALL_SPECS:
        default = f"`{s.default!r}`" if s.kind == "str" else f"`{s.default}`"
        unit = s.unit if s.unit not in ("", "1") else "-"
        lines.append(f"| `{s.name}` | {default} | {unit} | {s.range_text()} | "
                     f"{live[s.group]} | {s.description} |")
    return "\n".join(lines)


def modes_summary(params: ParameterSet) -> dict:
    """Everything ``mrig-sim modes --json`` prints."""
    config = ResonatorConfig.from_parameters(params)
    t0 = time.perf_counter()
    basis, coeffs = coefficients_for(config)
    elapsed = time.perf_counter() - t0
    mode = basis.mode
    a, b = config.geometry.outer_radius, config.geometry.inner_radius
    radii = np.linspace(b, a, 11)
    uu, _, vv, _ = mode.evaluate(radii)
    f1, f2 = coeffs.linear_frequencies()
    return {
        "mode_number": mode.mode_number,
        "frequency_hz": mode.frequency_hz,
        "omega_rad_s": mode.omega,
        "eigenvalue": mode.eigenvalue,
        "eta": basis.eta,
        "bryan_factor": basis.eta / mode.mode_number,
        "inertial_bryan_factor": 1.0 + basis.eta / mode.mode_number,
        "modal_mass_kg": basis.modal_mass,
        "t6_m2": basis.t6,
        "frequencies_hz": [f1 / (2 * math.pi), f2 / (2 * math.pi)],
        "frequency_split_hz": (f2 - f1) / (2 * math.pi),
        "principal_axis_rad": coeffs.principal_axis(),
        "mode_shape": {"r_m": radii, "U": uu, "V": vv},
        "bvp_mesh_points": int(len(mode.mesh)),
        "bvp_max_residual": mode.residual,
        "solve_time_s": elapsed,
    }


def cmd_modes(args: argparse.Namespace) -> int:
    s = modes_summary(_params(args))
    if args.json:
        _print_json(s)
        return 0
    print(f"mode number n           {s['mode_number']}")
    print(f"natural frequency       {s['frequency_hz'] / 1e6:.6f} MHz (ideal disk)")
    print(f"defect-split pair       {s['frequencies_hz'][0] / 1e6:.6f} / "
          f"{s['frequencies_hz'][1] / 1e6:.6f} MHz (split {s['frequency_split_hz']:.4g} Hz, "
          f"principal axis {s['principal_axis_rad']:.4f} rad)")
    print(f"eta                     {s['eta']:.6f} (modal angle rate / base rate)")
    print(f"Bryan factor            {s['bryan_factor']:.6f} (pattern rate on the disk / base "
          f"rate, case frame; inertial {s['inertial_bryan_factor']:.6f})")
    print(f"modal mass              {s['modal_mass_kg']:.6e} kg")
    print("mode shape (U(a) = 1):   r [um]     U         V")
    for r, uu, vv in zip(s["mode_shape"]["r_m"], s["mode_shape"]["U"], s["mode_shape"]["V"],
                         strict=True):
        print(f"                        {r * 1e6:7.2f}  {uu:+.5f}  {vv:+.5f}")
    print(f"solve_bvp: {s['bvp_mesh_points']} mesh points, residual {s['bvp_max_residual']:.1e}, "
          f"eigenproblem + reduction {s['solve_time_s'] * 1e3:.0f} ms")
    return 0


def coefficients_summary(params: ParameterSet) -> dict:
    """Everything ``mrig-sim coefficients --json`` prints."""
    from mrig_sim.dynamics.precession import gyroscopic_scale_correction  # noqa: PLC0415

    config = ResonatorConfig.from_parameters(params)
    basis, coeffs = coefficients_for(config)
    f_mech = basis.omega / (2 * math.pi)
    soft = coeffs.linear_frequencies(include_electrostatic=True)
    mech = coeffs.linear_frequencies()
    return {
        "coefficients": coeffs.named(),
        "paper_labels": PAPER_LABELS,
        "omega_rad_s": basis.omega,
        "frequency_hz": f_mech,
        "voltage_squared_V2": dict(zip(("P0", "P1", "P2"), coeffs.voltage_squared, strict=True)),
        "static_frequency_shift_hz": float(np.mean(soft) - np.mean(mech)) / (2 * math.pi),
        # the working pair at the operating point: mass and stiffness defects plus the static
        # electrostatic stiffness e P0 E2 (voltages, gap harmonic); ``modes`` reports the
        # mechanical pair only (no voltages)
        "frequencies_hz": [f / (2 * math.pi) for f in soft],
        "frequency_split_hz": float(soft[1] - soft[0]) / (2 * math.pi),
        "mechanical_frequency_split_hz": float(mech[1] - mech[0]) / (2 * math.pi),
        "electrostatics_model": coeffs.electrostatics_model,
        "pump_frequency_hz": (2.0 + coeffs.detuning) * f_mech,
        "detuning_mode": config.excitation.detuning_mode,
        # eta_eff/eta - 1 of the pumped standing wave (second order, docs/model.md s. 7)
        "scale_factor_correction": gyroscopic_scale_correction(basis, coeffs),
    }


def cmd_coefficients(args: argparse.Namespace) -> int:
    s = coefficients_summary(_params(args))
    if args.json:
        _print_json(s)
        return 0
    print("coefficients of the dimensionless modal equations (tau = omega t):")
    for name, value in s["coefficients"].items():
        label = PAPER_LABELS.get(name, "")
        print(f"  {name:<24} {value:+.6e}  {label}")
    print(f"static electrostatic frequency shift  {s['static_frequency_shift_hz']:+.3f} Hz")
    print(f"frequency split at the operating point {s['frequency_split_hz']:.6g} Hz "
          f"(mechanical {s['mechanical_frequency_split_hz']:.6g} Hz)")
    print(f"pump frequency Lambda/2pi             {s['pump_frequency_hz'] / 1e6:.6f} MHz "
          f"({s['detuning_mode']})")
    print(f"scale factor eta_eff/eta - 1          {s['scale_factor_correction']:+.6e} "
          "(second order, pumped standing wave)")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from mrig_sim.sensor.run import simulate  # noqa: PLC0415 - keeps 'modes' start-up small

    if getattr(args, "seed", None) is not None:
        args.assignments = [*args.assignments, f"seed={args.seed}"]
    if args.model == "averaged":        # the compute budget (README): warn before a slow run
        from mrig_sim.sensor.run import batch_cost_warning  # noqa: PLC0415

        warning = batch_cost_warning(_params(args), args.duration,
                                     parse_profile(args.rate_profile, args.duration))
        if warning:
            print(f"mrig-sim simulate: {warning}", file=sys.stderr)
    if getattr(args, "out", None):
        from .analysis_commands import simulate_to_bag  # noqa: PLC0415

        return simulate_to_bag(args)
    if getattr(args, "change", None):
        raise ValueError("--change needs --out (parameter changes are recorded in the bag)")
    params = _params(args)
    profile = parse_profile(args.rate_profile, args.duration)
    progress = _progress_bar(args.duration, quiet=args.quiet)
    output_rate = 1000.0 if args.output_rate is None else args.output_rate
    try:
        result = simulate(params, profile, args.duration, output_rate, args.model,
                          progress=progress)
    finally:
        if progress is not None:
            progress.close()
    if args.csv:
        header = ",".join(result.CSV_COLUMNS)
        np.savetxt(args.csv, result.csv_rows(), delimiter=",", header=header, comments="",
                   fmt="%.17g")
    if args.json:
        _print_json(result.summary)
    else:
        s = result.summary
        print(f"status                 {s['status']}" + (f" ({s['message']})" if s["message"]
                                                         else ""))
        print(f"true angle             {s['true_angle_rad']:+.9f} rad")
        print(f"estimated angle        {s['estimated_angle_rad']:+.9f} rad")
        print(f"precession (measured)  {s['measured_precession_rate_rad_s']:+.9f} rad/s (modal, "
              f"last constant-rate segment, whole half-turns)")
        print(f"precession (analytic)  {s['analytic_precession_rate_rad_s']:+.9f} rad/s (Adler "
              f"reduction; lock-in {s['lock_in_rate_rad_s']:.4g} rad/s)")
        print(f"precession (paper)     {s['paper_precession_rate_rad_s']:+.9f} rad/s (4.7 on "
              f"the recorded r, q)")
        print(f"energy / quadrature    {s['energy']:.6e} / {s['quadrature']:+.3e}")
        print(f"rim amplitude max      {s['amplitude_max']:.4f} of the gap")
        ctrl = s.get("control", {})
        if "amplitude_setpoint" in ctrl:          # whole_angle loops (docs/model.md 17)
            print(f"control (whole_angle)  r set-point {ctrl['amplitude_setpoint']:.4f}, "
                  f"error {ctrl['amplitude_error']:+.2e}, q {ctrl['quadrature_filtered']:+.2e}, "
                  f"u_A {ctrl['pump_command']:+.4f}, u_Q {ctrl['quadrature_command_v2']:+.4g} "
                  f"V^2, saturated: {' '.join(ctrl['saturated']) or 'none'}")
    if result.status == "contact":
        print(f"mrig-sim: {result.message}", file=sys.stderr)
    return 0


class _Progress:
    def __init__(self, total: float) -> None:
        from tqdm import tqdm  # noqa: PLC0415

        self._bar = tqdm(total=total, unit="s", unit_scale=False, desc="simulate",
                         bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
        self._last = 0.0

    def __call__(self, t: float) -> None:
        if t - self._last >= 0.01 * self._bar.total or t >= self._bar.total:
            self._bar.update(t - self._last)
            self._last = t

    def close(self) -> None:
        self._bar.close()


def _progress_bar(duration: float, quiet: bool) -> _Progress | None:
    """A tqdm bar on stderr for long runs (not with --quiet or when stderr is not a TTY)."""
    if quiet or not sys.stderr.isatty() or duration < 2.0:
        return None
    return _Progress(duration)
