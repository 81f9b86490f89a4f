"""Studies on the model: grids of runs (:mod:`.sweep`) and the reproduction of the paper.

These are the host's users of :mod:`sim_backend.model`: they run the physics offline and report on
it (tables, SVG pictures). The dependency points one way, from here to the model; nothing in
``sim_backend`` imports this package or the plotting it uses.
"""
