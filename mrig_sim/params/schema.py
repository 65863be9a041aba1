"""The one parameter schema shared by YAML files, ROS parameters and ``--set``.

Every input of the simulator has exactly one dotted name (``geometry.outer_radius``), one SI
unit, one type, one default and one allowed range.  The ROS node declares its parameters from
this table (descriptors with the description, unit and range), the CLI parses ``--set`` and
``--config`` against it, and the resonator / dynamics objects are built from the validated
values.  Ranges are inclusive unless ``min_exclusive`` / ``max_exclusive`` is set; exclusive
bounds are checked here because ROS ``FloatingPointRange`` can only express inclusive ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ParameterSpec:
    """Description of one parameter.

    Attributes:
        name: dotted name, e.g. ``geometry.outer_radius``.
        kind: ``float``, ``int``, ``str``, ``bool`` or ``float_array`` (a fixed-length
            tuple of floats, ROS DOUBLE_ARRAY; ``minimum``/``maximum`` bound every element).
        default: default value (of type ``kind``).
        unit: SI unit string ("m", "Pa", "V", "rad", "1" for dimensionless, "" for none).
        description: one line for ``--help`` and the ROS descriptor.
        minimum, maximum: inclusive numeric range (None: unbounded).
        min_exclusive, max_exclusive: make the corresponding bound exclusive.
        choices: allowed strings for ``kind == "str"`` (None: any string).
        group: ``structure`` (geometry, material, mode number: re-solves the eigenproblem),
            ``tuning`` (voltages, detuning, defects, Q, electrodes: cheap, applied between two
            integration steps), ``run`` (initial conditions, integration), ``node`` (ROS only).
    """

    name: str
    kind: str
    default: object
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    group: str = "structure"
    length: int | None = None

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``(0, 0.1] m``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return "any string"
        lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
        hi = "inf" if self.maximum is None else f"{self.maximum:g}"
        left = "(" if (self.minimum is None or self.min_exclusive) else "["
        right = ")" if (self.maximum is None or self.max_exclusive) else "]"
        unit = f" {self.unit}" if self.unit not in ("", "1") else ""
        if self.kind == "float_array":
            return f"{self.length} values, each in {left}{lo}, {hi}{right}{unit}"
        return f"{left}{lo}, {hi}{right}{unit}"


def _f(name, default, unit, description, lo=None, hi=None, lo_ex=False, hi_ex=False,
       group="structure") -> ParameterSpec:
    return ParameterSpec(name, "float", float(default), unit, description, lo, hi, lo_ex, hi_ex,
                         None, group)


SPECS: tuple[ParameterSpec, ...] = (
    # --- geometry and material (Table 1 of the paper) ---------------------------------------
    _f("geometry.outer_radius", 420e-6, "m", "outer radius a of the annular disk", 0.0, 0.1,
       lo_ex=True),
    _f("geometry.inner_radius", 210e-6, "m", "inner radius b of the annular disk (b < a)",
       0.0, 0.1, lo_ex=True),
    _f("geometry.gap", 270e-9, "m", "capacitive gap d between the rim and the electrodes",
       0.0, 1e-3, lo_ex=True),
    _f("geometry.height", 40e-6, "m", "disk height (thickness along z) h", 0.0, 0.01,
       lo_ex=True),
    _f("material.youngs_modulus", 170e9, "Pa", "mean Young's modulus E0", 0.0, 2e12,
       lo_ex=True),
    _f("material.poisson_ratio", 0.266, "1", "Poisson's ratio nu (plane stress)", -1.0, 0.5,
       lo_ex=True, hi_ex=True),
    _f("material.density", 2329.0, "kg/m^3", "mean density rho0", 0.0, 1e5, lo_ex=True),
    _f("resonator.quality_factor", 68230.0, "1", "quality factor Q of the working modes",
       0.0, 1e12, lo_ex=True, group="tuning"),
    ParameterSpec("resonator.mode_number", "int", 3, "1",
                  "circumferential wave number n of the working mode pair (cos n phi, sin n phi)",
                  2, 20),
    _f("electrodes.coverage", 1.0, "1",
       "fraction of the rim circumference covered by electrodes (scales the electrostatic "
       "terms; 1 = full rim, as in the paper)", 0.0, 1.0, lo_ex=True, group="tuning"),
    ParameterSpec("electrostatics.model", "str", "exact", "",
                  "'exact': the co-energy integrated exactly over the rim and the exact 0/1 "
                  "meander harmonics; 'quartic': the paper's 4th-order co-energy and "
                  "first-harmonic meander (for comparing with the paper's figures)",
                  choices=("exact", "quartic"), group="tuning"),
    # --- excitation -----------------------------------------------------------------------
    _f("excitation.dc_voltage", 10.0, "V", "DC voltage W on every electrode group", 0.0, 200.0,
       group="tuning"),
    _f("excitation.ac_voltage", 4.0, "V",
       "amplitude dW of the 0/1 meander added to W (V = W + dW M(t))", 0.0, 200.0,
       group="tuning"),
    ParameterSpec("excitation.trim_voltages", "float_array", (0.0, 0.0, 0.0, 0.0), "V",
                  "DC trim of the four electrode groups (electrode j at 15 deg j is in group "
                  "j mod 4; group g sits at W + trim_g; each W + trim_g must lie in [0, 200] V)",
                  -200.0, 200.0, group="tuning", length=4),
    ParameterSpec("excitation.isotropic_pump", "bool", False, "",
                  "each group's meander amplitude dW_g set so that its pump coefficient "
                  "2 (W + trim_g) dW_g + dW_g^2 is the groups' mean: the trims then change "
                  "only the static 2n harmonic (docs/model.md 17.4); false: one dW for all "
                  "groups (the paper's device)", group="tuning"),
    _f("excitation.detuning", -6.5e-4, "1",
       "pump detuning sigma1: pump frequency Lambda = (2 + sigma1) omega (omega at "
       "environment.reference_temperature); used when excitation.detuning_mode is 'fixed'", -0.1, 0.1, group="tuning"),
    ParameterSpec("excitation.detuning_mode", "str", "tongue_center", "",
                  "'tongue_center': the pump tracks twice the electrostatically softened "
                  "natural frequency (drive PLL); 'fixed': use excitation.detuning",
                  choices=("tongue_center", "fixed"), group="tuning"),
    _f("excitation.voltage_noise_density", 0.0, "V/Hz^0.5",
       "white noise of the DC bias W below the slow flow's band (one-sided; becomes "
       "frequency and pump noise; 0: off; ~1e-7 for a low-noise reference)", 0.0, 1.0,
       group="tuning"),
    # --- defects (eqs. 2.5-2.6) ------------------------------------------------------------
    _f("defects.density_amplitude", 0.0, "1",
       "relative amplitude d_rho of the 2n-th density harmonic", 0.0, 0.5, group="tuning"),
    _f("defects.density_angle", 0.0, "rad",
       "phase phi_rho of the density harmonic cos(2 n phi + phi_rho)", -TWO_PI, TWO_PI,
       group="tuning"),
    _f("defects.stiffness_amplitude", 0.0, "1",
       "relative amplitude d_E of the 2n-th Young's modulus harmonic", 0.0, 0.5,
       group="tuning"),
    _f("defects.stiffness_angle", 0.0, "rad",
       "phase phi_E of the stiffness harmonic cos(2 n phi + phi_E)", -TWO_PI, TWO_PI,
       group="tuning"),
    _f("defects.damping_mismatch", 0.0, "1",
       "damping mismatch delta: the two principal damping axes have 1/Q (1 +- delta/2)",
       0.0, 1.0, group="tuning"),
    _f("defects.damping_angle", 0.0, "rad",
       "physical angle on the disk of the more strongly damped axis (1/Q (1 + delta/2))",
       -TWO_PI, TWO_PI, group="tuning"),
    _f("defects.gap_amplitude", 0.0, "1",
       "relative amplitude g of the 2n-th gap harmonic d(phi) = d (1 + g cos(2 n phi + phi_g))",
       0.0, 0.5, group="tuning"),
    _f("defects.gap_angle", 0.0, "rad",
       "phase phi_g of the gap harmonic cos(2 n phi + phi_g)", -TWO_PI, TWO_PI,
       group="tuning"),
    # --- initial standing wave ---------------------------------------------------------------
    _f("initial.amplitude", 0.05, "1",
       "initial standing-wave amplitude (rim displacement / gap) at start and on reset",
       0.0, 0.95, lo_ex=True, group="run"),
    _f("initial.pattern_angle", 0.0, "rad",
       "initial physical standing-wave (antinode) angle on the disk, case frame",
       -TWO_PI, TWO_PI, group="run"),
    # --- sensor noise (seeded) ---------------------------------------------------------------
    _f("noise.angle_random_walk", 0.0, "rad/s^0.5",
       "white rate noise added to the readout, as angle random walk (0: the deterministic "
       "physics only; 2.9e-6 rad/s^0.5 = 0.01 deg/h^0.5)", 0.0, 1.0, group="run"),
    _f("noise.bias_instability", 0.0, "rad/s",
       "datasheet bias instability B: 1/f rate noise whose Allan floor is 0.664 B (IEEE 952; "
       "4.85e-6 rad/s = 1 deg/h)", 0.0, 1.0, group="run"),
    _f("noise.rate_random_walk", 0.0, "rad/s^1.5",
       "datasheet rate random walk K: Allan deviation K sqrt(tau/3) (IEEE 952; "
       "8.08e-8 rad/s^1.5 = 1 deg/h/h^0.5)", 0.0, 1.0, group="run"),
    ParameterSpec("noise.thermomechanical", "bool", True, "",
                  "thermomechanical (fluctuation-dissipation) force noise on both modes, "
                  "4 k_B T m omega / Q per mode (docs/model.md section 11)", group="run"),
    ParameterSpec("noise.readout", "bool", True, "",
                  "pick-off amplifier current noise and ADC quantisation noise in the "
                  "readout (docs/model.md section 12)", group="run"),
    ParameterSpec("seed", "int", 0, "", "seed of every random source (noise)", 0, 2**31 - 1,
                  group="run"),
    # --- environment ------------------------------------------------------------------------
    _f("environment.temperature", 300.0, "K",
       "temperature of the resonator (thermomechanical noise; E and Q through their "
       "temperature coefficients)", 0.0, 2000.0),
    _f("environment.reference_temperature", 300.0, "K",
       "temperature at which material.youngs_modulus and resonator.quality_factor hold",
       0.0, 2000.0, lo_ex=True),
    _f("material.youngs_modulus_tc", -60e-6, "1/K",
       "temperature coefficient of E: E(T) = E0 (1 + tc (T - T_ref)); -60 ppm/K for silicon "
       "(Hopcroft, Nix, Kenny, J. MEMS 19(2), 2010)", -0.01, 0.01),
    _f("resonator.quality_factor_tc", -1.0 / 300.0, "1/K",
       "temperature coefficient of Q: Q(T) = Q0 (1 + tc (T - T_ref)); -1/300 K: the "
       "thermoelastic limit Q^-1 ~ E alpha^2 T / C at 300 K (Lifshitz, Roukes, PRB 61, 2000)",
       -0.1, 0.1, group="tuning"),
    # --- readout chain (docs/model.md section 12) ------------------------------------------
    _f("readout.bias_voltage", 10.0, "V",
       "DC bias of the two pick-off electrodes (at the C and the S antinode)", 0.0, 200.0,
       lo_ex=True, group="run"),
    _f("readout.current_noise_density", 2e-12, "A/Hz^0.5",
       "input-referred current noise of the pick-off transimpedance amplifier at the "
       "resonance (default: e_n 2 pi f C_in = 7 nV/Hz^0.5 x 2 pi x 4.53 MHz x 10 pF, "
       "OPA656-class op-amp)", 0.0, 1e-6, group="run"),
    ParameterSpec("readout.adc_bits", "int", 16, "1",
                  "resolution of the pick-off ADC (bipolar, +-readout.adc_full_scale)", 4, 32,
                  group="run"),
    _f("readout.adc_full_scale", 50e-6, "A",
       "ADC full scale as pick-off current amplitude (a larger signal clips: data not valid)",
       0.0, 1.0, lo_ex=True, group="run"),
    _f("readout.adc_sample_rate", 20e6, "Hz",
       "ADC sample rate (spreads the quantisation noise over half of it)", 1e3, 1e10,
       group="run"),
    _f("readout.bandwidth", 100.0, "Hz",
       "-3 dB bandwidth of the first-order low-pass after the demodulator", 0.0, 1e5,
       lo_ex=True, group="run"),
    _f("readout.output_range", 100.0, "rad/s",
       "full scale of the rate output; larger values are clipped", 0.0, 1e4, lo_ex=True,
       group="run"),
    # --- whole-angle control loops (docs/model.md section 17) -------------------------------
    ParameterSpec("control.mode", "str", "open_loop", "",
                  "'open_loop': the paper's device (pump only); 'whole_angle': amplitude loop "
                  "on the pump depth and quadrature loop on the 2n-harmonic group DC voltages",
                  choices=("open_loop", "whole_angle"), group="tuning"),
    _f("control.amplitude_setpoint", 0.4, "1",
       "major semi-axis r held by the amplitude loop (fraction of the gap)", 0.0, 0.9,
       lo_ex=True, group="tuning"),
    _f("control.amplitude_gain", 100.0, "1/s",
       "integral rate k_A of the amplitude loop (its closed-loop rate at low gain; stable "
       "below the limit of docs/model.md 17.3)", 0.0, 1e5, group="tuning"),
    _f("control.quadrature_gain", 800.0, "1/s",
       "integral rate k_Q of the quadrature loop (stable for k_Q < |lambda_q| + 2 pi "
       "control.filter_bandwidth, docs/model.md 17.3)", 0.0, 1e5, group="tuning"),
    _f("control.filter_bandwidth", 200.0, "Hz",
       "-3 dB bandwidth of the loops' first-order demodulator low-pass (the loop delay)",
       1.0, 1e4, group="tuning"),
    ParameterSpec("control.damping_compensation", "bool", False, "",
                  "whole_angle only: identify the damping mismatch from the amplitude loop's "
                  "command u_A(theta) and cancel its drift with a pumped 2n-harmonic coupling "
                  "(docs/model.md 17.8)", group="tuning"),
    _f("control.identification_rate", 1.0, "1/s",
       "adaptation rate gamma of the damping identification (LMS on u_A(theta); keep it well "
       "below 2|eta Omega|, docs/model.md 17.8)", 0.0, 1e3, lo_ex=True, group="tuning"),
    # --- integration ------------------------------------------------------------------------
    _f("integration.max_step", 2.5e-4, "s",
       "largest internal RK4 step of the slow flow (a smaller one is used automatically when "
       "the linearised dynamics needs it)", 1e-7, 1e-2, group="run"),
)

#: parameters of the ROS node only (declared by the node; accepted and ignored by the CLI)
NODE_SPECS: tuple[ParameterSpec, ...] = (
    _f("publish_rate", 200.0, "Hz", "rate of the imu output and of the integration steps",
       1.0, 5000.0, group="node"),
    _f("resonator_topics_rate", 100.0, "Hz", "rate of the resonator/* topics (at most "
       "publish_rate: each is published at the first step at or after every multiple of "
       "1/resonator_topics_rate; the imu alone runs at publish_rate)", 1.0, 5000.0,
       group="node"),
    ParameterSpec("frame_id", "str", "imu_link", "", "frame_id of the published Imu (REP 145)",
                  group="node"),
    ParameterSpec("rate_input.source", "str", "topic", "",
                  "'topic': true rate from the angular_rate topic; 'profile': from "
                  "rate_input.profile", choices=("topic", "profile"), group="node"),
    ParameterSpec("rate_input.type", "str", "vector3_stamped", "",
                  "message type of the angular_rate topic (z component used)",
                  choices=("vector3_stamped", "twist_stamped", "imu", "odometry"),
                  group="node"),
    ParameterSpec("rate_input.profile", "str", "constant:0.0", "",
                  "built-in rate profile SPEC (same syntax as mrig-sim simulate "
                  "--rate-profile), time from node start", group="node"),
    _f("rate_input.timeout", 0.5, "s",
       "without a rate message for this long the node holds zero rate and warns", 0.001,
       3600.0, group="node"),
    _f("rate_input.max_rate", 100.0, "rad/s", "rate commands with a larger |z| are dropped",
       0.0, 1000.0, lo_ex=True, group="node"),
    _f("imu.angular_velocity_variance", 0.0, "(rad/s)^2",
       "override of the z angular-velocity variance (0: computed from the model)", 0.0, 1e6,
       group="node"),
    _f("imu.unmeasured_axis_variance", 1e6, "(rad/s)^2",
       "variance reported for the unmeasured x/y angular velocity and roll/pitch", 0.0, 1e12,
       lo_ex=True, group="node"),
    _f("time.max_jump", 0.1, "s",
       "largest sim-time (/clock) step integrated at once; a larger jump is clamped with a "
       "warning (never below 3 publish periods; on the wall clock only stalls > 10 s are "
       "clamped)", 1e-4, 10.0, group="node"),
    ParameterSpec("recording.enabled", "bool", False, "",
                  "record a rosbag2 (MCAP) bag of everything the node publishes", group="node"),
    ParameterSpec("recording.path", "str", "", "",
                  "bag directory ('' = mrig_gyro_<time> in the working directory); an "
                  "existing path gets a _1, _2, ... suffix, never overwritten", group="node"),
)

ALL_SPECS: tuple[ParameterSpec, ...] = SPECS + NODE_SPECS
SPECS_BY_NAME: dict[str, ParameterSpec] = {s.name: s for s in ALL_SPECS}
CORE_NAMES: frozenset[str] = frozenset(s.name for s in SPECS)


def defaults() -> dict[str, object]:
    """Default value of every parameter (core and node), keyed by dotted name."""
    return {s.name: s.default for s in ALL_SPECS}
