"""Parameter sweeps: a grid of experiments run on threads or Ray (loopback only), written as one ``sweep.csv``.

The front door (``from diffbot_mj import sweep``): state a sweep (:func:`parse_grid`, :func:`make_spec`,
:class:`SweepSpec`), run it into a folder (:func:`run_to_folder`, resumable, interrupted as
:class:`SweepInterrupted`) or in memory (:func:`run_in_memory`), on an engine (:func:`make_engine`,
:func:`usable_cores`), and read its :class:`SweepOutcome`. Behind it, each private module owns one part:

* ``_grid``: the grid parsed from ``--grid`` and :class:`SweepSpec`, every value checked before anything runs.
* ``_cost``, ``_batch``: the floor (the plugin's own rollout rate over a whole run) and each map's throughput
  against it; a chunk's open-loop points rolled out together in one ``mujoco.rollout``.
* ``_references``: the analytic references the points share, computed once per process.
* ``_point``: one grid point run (an experiment through ``comparison.compare``, or a closed loop) and reduced
  to its row.
* ``_worker``: what a worker runs (a chunk of points); a Ray worker imports it, so nothing it imports draws.
* ``_engines``, ``_ray_engine``, ``_cores``, ``_ray_reaper``: where the chunks run (threads in this process, or
  Ray), the counts checked against the cores; a local Ray instance's processes ended when the driver dies
  however it dies.
* ``_files``, ``_report``, ``_figures``: ``sweep.csv`` and its manifest, what ``--resume`` checks; the
  rows' summary and ``sweep.md``; ``sweep.png`` and the validity map (matplotlib, imported only to draw).
* ``_driver``: :func:`run_to_folder` and :func:`run_in_memory`.
"""

from __future__ import annotations

from ._driver import (SweepInterrupted, SweepOutcome, SweepProgress, SweepSpec, make_spec, parse_grid, run_in_memory,
                      run_to_folder)
from ._cores import usable_cores
from ._engines import make_engine
from ._files import CSV_NAME
from ._point import SETTLE_S

__all__ = ["SweepSpec", "make_spec", "parse_grid", "SweepOutcome", "SweepProgress", "SweepInterrupted",
           "run_to_folder", "run_in_memory", "make_engine", "usable_cores", "CSV_NAME", "SETTLE_S"]
