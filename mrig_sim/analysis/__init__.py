"""Analysis on top of the model.

* :mod:`.figures` -- the paper's figures reproduced with this model (``mrig-sim figures``);
  one module per figure (``figures.fig17_transition_curves`` ...), the registry and driver in
  ``figures.registry``; their numerics (tongue, FRF branches, limit-cycle rates, phase
  reduction sweeps) live in :mod:`mrig_sim.dynamics.tongue`,
  :mod:`mrig_sim.dynamics.frequency_response` and :mod:`mrig_sim.dynamics.limit_cycle`;
* :mod:`.bagdata` -- read a node or batch bag with ``rosbags`` into arrays;
* :mod:`.analyze` -- segments, measured vs analytic precession (eq. 4.7), drift, angle error
  (``mrig-sim analyze``); :mod:`.plots` -- its PNGs;
* :mod:`.compare` -- bag-to-bag regression, sample-exact or statistical (``mrig-sim compare``);
* :mod:`.references` -- the reference bags of ``test/data`` (``mrig-sim regen-references``).
"""
