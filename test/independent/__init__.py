"""Independent reference solvers used by the tests (no mrig_sim code is imported here)."""
