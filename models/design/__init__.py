"""The design framework: from measured data and isometric tests to an actuator for a target loop.

:mod:`.isometric` (isometric test analysis, App. B–D), :mod:`.identify` (parameter
identification from measured P(t), Q(t), x(t)), :mod:`.design` (the search over actuators,
modules, currents and loads), :mod:`.uncertainty` (intervals from parameter spread) and
:mod:`.scaleout` (the same search on a Dask cluster). It builds on :mod:`softventricle.models.physics`
and never on MuJoCo, the environments or the controllers.
"""
