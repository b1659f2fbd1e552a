"""The bilevel pipeline as stages: flight data -> problems -> search -> plan.

:mod:`~mctp.pipeline.geometry` (a scenario's flight data, its errors in the scenario's
terms), :mod:`~mctp.pipeline.problems` (the two levels' inputs on them),
:mod:`~mctp.pipeline.levels` (the backends and when they stop),
:mod:`~mctp.pipeline.search` (the upper level with the hold loop,
:mod:`~mctp.pipeline.oracle`), :mod:`~mctp.pipeline.deconflict` (the final lower solve),
:mod:`~mctp.pipeline.records` (the plan's stats and header); :mod:`~mctp.pipeline.bilevel`
(``solve``) and :mod:`~mctp.pipeline.hold` (``hold``) run them.
"""
