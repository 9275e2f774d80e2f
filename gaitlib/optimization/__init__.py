"""Gait optimisation (26) and speed sweeps.

- :mod:`.nlp`: plumbing shared by every NLP of the package (solver build, scaling, knee bounds)
- :mod:`.gait`: problem (26), :class:`~gaitlib.optimization.gait.GaitSolution`
- :mod:`.sweep`: (26) over a speed grid, polished from neighbours
"""
