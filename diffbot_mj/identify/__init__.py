"""``diffbot identify``: the physical parameters fitted to a run log (MCAP or CSV), with honest intervals.

The front door, lazy: importing it loads nothing, so the command line can add the command's options
(:func:`add_parser`, light) without the fit's scipy.stats and scipy.signal, which would cost every command
0.5 s of CPU at start; a name is imported from its module when first used. Behind it:

* ``_options``: the command's options (:func:`add_parser`, :data:`DEFAULT_FISHER_NOISE`).
* ``_logs``: the logs it reads (:func:`read_log`: MCAP or CSV, their values and size checked before the fit;
  :func:`default_model`, the model a log's metadata implies).
* ``_command``: :func:`cmd_identify`, the fit or the Fisher report (:func:`fisher_report`) of one log and its
  exit code.
* ``_report``: the fit's files (:func:`write_outputs`: identified.toml, identify.json, identify.md, the HTML
  page), with the figures of ``_figures`` (fit, residuals, their autocorrelation, the intervals).
* ``_mjsysid``: the same fit through MuJoCo's own ``mujoco.sysid``, the coverage benchmark's anchor.
"""

from __future__ import annotations

from ..lazy import front_door

#: public name -> the private module that owns it
_EXPORTS = {
    "cmd_identify": "_command", "fisher_report": "_command",
    "add_parser": "_options", "DEFAULT_FISHER_NOISE": "_options",
    "read_log": "_logs", "default_model": "_logs",
    "write_outputs": "_report",
}

__all__ = [*_EXPORTS]

__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
