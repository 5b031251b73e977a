"""Design-space studies: robot and template parameters x gaits, on one machine or a cluster.

``slipgait design sweep --study FILE.toml --out DIR [--scheduler ADDRESS | --workers N]``
solves a periodic gait for every point of a grid, a Latin hypercube or a one-at-a-time design
over link masses, lengths, CoM distances, inertias, the SLIP stiffness, the speed and the hop
height (a gait on request: the gentlest gait at that speed), with its metrics and its open-
and (optionally) closed-loop multipliers, and writes the results as Parquet (one file per
finished chunk: a study survives kills and lost workers), with the Pareto front of peak
torque, cost of transport and speed and, one at a time, each parameter's effect.

Modules: :mod:`~slipgait.design.study` (the study file, points, ids, chunks),
:mod:`~slipgait.design.solve` (one point: the pluggable point solver),
:mod:`~slipgait.design.store` (the directory and its Parquet files),
:mod:`~slipgait.design.run` (plan, executor, resume, front), :mod:`~slipgait.design.pareto`,
:mod:`~slipgait.design.sensitivity` (one at a time), :mod:`~slipgait.design.figure` (plotting
only).  Executors come from :mod:`slipgait.cluster`.

Layering: this package is a job (the layer below ``cli``): it uses io, analysis, simulation
and models; nothing below it imports it.  :mod:`~slipgait.design.solve` imports no plotting.
"""

__all__ = ["study", "solve", "store", "run", "pareto", "sensitivity", "figure"]
