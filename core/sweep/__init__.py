"""Parameter sweeps: the paper's merge study (Fig. 3, equation 5) and simulation studies.

- :mod:`~collabslam.sweep.spec`     the sweep YAML, checked; its cells
- :mod:`~collabslam.sweep.tasks`    what a worker runs (a merge cell, a simulation cell,
  the stages of a scenario pair)
- :mod:`~collabslam.sweep.execute`  this process, a local process pool, or Dask
- :mod:`~collabslam.sweep.runner`   the results folder: resuming, atomic rows, tables
- :mod:`~collabslam.sweep.summary`  aggregates for the summary table
- :mod:`~collabslam.sweep.plots`    the figures (optional matplotlib)

The sweep runs both the merge and the simulator, so it is a layer of its own between the
commands and ``sim | render`` (docs/architecture.md).
"""
