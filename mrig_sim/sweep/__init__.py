"""Monte Carlo tolerance and yield studies (``mrig-sim sweep``) on Dask.

Modules: :mod:`~mrig_sim.sweep.spec` (SPEC parsing and validation),
:mod:`~mrig_sim.sweep.sampling` (distributions, SeedSequence spawning per run),
:mod:`~mrig_sim.sweep.metrics` (one run's metrics with the batch API),
:mod:`~mrig_sim.sweep.runner` (the chunk runner: the seam for an ensemble kernel),
:mod:`~mrig_sim.sweep.engine` (Dask tasks, chunk files, resume, assembly),
:mod:`~mrig_sim.sweep.report` (summary.json, table, figures), :mod:`~mrig_sim.sweep.command`.
"""
