"""mrig_sim: a virtual MEMS rate-integrating gyroscope (disk resonator, parametric excitation)."""

__version__ = "0.1.0"

