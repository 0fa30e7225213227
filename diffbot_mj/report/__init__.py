"""The main job's report and figures: report.md and report.html, the paper's tables reproduced, matplotlib plots.

The front door, lazy: importing it loads nothing (the plots load matplotlib, the report markdown-it), so a
command that draws nothing pays for neither. Behind it:

* ``_document``: the report (:func:`render_markdown` of the :class:`ScenarioResult` s and :class:`SteadyResult`
  s, :func:`with_contents`, :func:`markdown_to_html`; the Foxglove layout's name :data:`LAYOUT_NAME`).
* ``_reproduction``: the paper's printed tables against the computed ones (:func:`reproduction_markdown`,
  :func:`write_reproduction`: docs/reproduction.md).
* ``_plots``: the figures of a scenario (:func:`plot_dynamics`, :func:`plot_trajectory`: PNG and SVG).
"""

from __future__ import annotations

from ..lazy import front_door

#: public name -> the private module that owns it
_EXPORTS = {
    "LAYOUT_NAME": "_document", "ScenarioResult": "_document", "SteadyResult": "_document",
    "markdown_to_html": "_document", "render_markdown": "_document", "with_contents": "_document",
    "reproduction_markdown": "_reproduction", "write_reproduction": "_reproduction",
    "plot_dynamics": "_plots", "plot_trajectory": "_plots",
}

__all__ = [*_EXPORTS]

__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
