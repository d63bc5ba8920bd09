"""Plots, animations and HTML reports of simulation results (no pyplot global state).

Compute → result → draw: every function takes a :class:`~formationlab.result.SimulationResult`
(or several) and returns a :class:`matplotlib.figure.Figure` or writes files. Drawing code never
runs inside the simulation.
"""

from formationlab.viz.animation import AnimationError, animate, find_ffmpeg
from formationlab.viz.plots import (
    plot,
    plot_compare,
    plot_compare_trajectories,
    plot_errors,
    plot_heading_speed,
    plot_inputs,
    plot_trajectories,
)
from formationlab.viz.report import (
    FIGURE_FILES,
    format_value,
    save_compare_figures,
    save_figures,
    write_compare_report,
    write_report,
)

__all__ = [
    "FIGURE_FILES",
    "AnimationError",
    "animate",
    "find_ffmpeg",
    "format_value",
    "plot",
    "plot_compare",
    "plot_compare_trajectories",
    "plot_errors",
    "plot_heading_speed",
    "plot_inputs",
    "plot_trajectories",
    "save_compare_figures",
    "save_figures",
    "write_compare_report",
    "write_report",
]
