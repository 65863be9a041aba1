"""Analysis on top of the model: the paper's figures (:mod:`mrig_sim.analysis.figures`)."""
