"""The studies' figures: a Plot (analysis.py, the figure as data) drawn with matplotlib into a PNG.
Nothing here judges or computes a claim; the analyses do, without drawing."""

from __future__ import annotations

import io
from typing import Any

from forklift_cosim.orchestration.campaign.analysis import Plot

FIGURE_SIZE = (7.0, 3.4)  # in: the page's column
DPI = 90


def draw(plot: Plot, ax: Any) -> None:
    """The plot's curves, bars, histograms and marks on one matplotlib axis."""
    for line in plot.lines:
        options = {k: v for k, v in (("color", line.color), ("lw", line.width)) if v is not None}
        ax.plot(line.x, line.y, line.style, label=line.label, **options)
    for bars in plot.bars:
        ax.bar(bars.x, bars.height, bars.width, label=bars.label)
    for histogram in plot.histograms:
        ax.hist(histogram.values, bins=histogram.bins, histtype="step", label=histogram.label)
    for mark in plot.marks:
        if mark.level is not None:
            ax.axhline(mark.level, color=mark.color, ls=mark.style, label=mark.label)
        elif len(mark.at) == 2:
            ax.axvspan(*mark.at, color=mark.color, alpha=0.15, label=mark.label)
        else:
            ax.axvline(mark.at[0], color=mark.color, ls=mark.style, label=mark.label)
    if plot.xscale != "linear":
        ax.set_xscale(plot.xscale)
    if plot.yscale == "symlog":
        ax.set_yscale("symlog", linthresh=plot.linthresh)
    elif plot.yscale != "linear":
        ax.set_yscale(plot.yscale)
    if plot.ylim is not None:
        ax.set_ylim(*plot.ylim)
    if plot.equal_aspect:
        ax.set_aspect("equal", adjustable="datalim")
    if plot.xticks is not None:
        ax.set_xticks(plot.xticks[0], plot.xticks[1], fontsize=7)
    ax.set_xlabel(plot.xlabel)
    if plot.ylabel:
        ax.set_ylabel(plot.ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[1]:  # a legend only of what is labelled
        ax.legend(fontsize=8)


def png(plot: Plot) -> bytes:
    """The plot as a PNG (Agg, no display)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=FIGURE_SIZE)
    ax = figure.add_subplot()
    draw(plot, ax)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()
