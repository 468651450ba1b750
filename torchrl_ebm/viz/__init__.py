"""Figures: energy landscape, latent plan, latent-distance map, learning curves, evaluation rollouts, the results
table (matplotlib, Agg)."""
from torchrl_ebm.viz.figures import (
    plot_energy_landscape,
    plot_latent_descent,
    plot_latent_distance_map,
    plot_latent_plan,
    plot_latent_profile,
    plot_learning_curves,
    plot_rollouts,
    plot_dataset_coverage,
    save_figure,
)
from torchrl_ebm.viz.maze_plot import draw_maze
from torchrl_ebm.viz.table import build_table

__all__ = ["draw_maze", "plot_energy_landscape", "plot_latent_plan", "plot_latent_distance_map",
           "plot_latent_profile", "plot_latent_descent", "plot_learning_curves", "plot_rollouts", "plot_dataset_coverage", "save_figure", "build_table"]
