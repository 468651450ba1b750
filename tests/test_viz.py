import numpy as np
import pytest
import torch

from torchrl_ebm.maze import maze_layout
from torchrl_ebm.modules import HilbertEncoder, TransitionEnergy
from torchrl_ebm.planning import EnergyPlanner
from torchrl_ebm.viz import plot_energy_landscape, plot_latent_distance_map, plot_latent_plan, plot_learning_curves, \
    plot_rollouts, save_figure


def test_figures_are_written(tmp_path):
    torch.manual_seed(0)
    layout = maze_layout("medium")
    cells = torch.tensor([layout.ij_to_xy(c) for c in layout.free_cells], dtype=torch.float32)
    obs = cells.repeat(10, 1) + torch.rand(10 * len(cells), 2) * 2 - 1
    enc, energy = HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,))
    start, goal = torch.tensor([0.0, 0.0]), torch.tensor([20.0, 20.0])
    figs = {
        "landscape": plot_energy_landscape(energy, enc, obs, start, goal, layout),
        "plan": plot_latent_plan(EnergyPlanner(enc, energy, steps=2), obs, start, goal, layout, n=5),
        "distance": plot_latent_distance_map(enc, obs, start, layout),
    }
    titles = [a.get_title() for a in figs["landscape"].axes if a.get_title()]
    assert titles == ["composed  E(z_t, z) + E(z, z_goal)", "one-step  E(z_t, z)"]
    assert "Spearman" in figs["distance"]._suptitle.get_text()
    scalars = tmp_path / "scalars"
    (scalars / "val").mkdir(parents=True)
    (scalars / "loss.csv").write_text("1,3.0\n2,2.0\n2,1.5\n")  # a resumed run repeats step 2: last wins
    (scalars / "val" / "loss.csv").write_text("2,2.5\n")
    figs["curves"] = plot_learning_curves(scalars, ["loss", "missing"])
    path = np.stack([np.linspace(0, 20, 30), np.linspace(0, 20, 30)], -1)
    paths = {f"task{k}": {"xy": np.stack([path, np.where(np.arange(30)[:, None] < 10, path, np.nan)]),
                          "goal": np.array([[20.0, 20.0], [20.0, 20.0]]), "success": np.array([True, False])}
             for k in range(1, 7)}
    figs["rollouts"] = plot_rollouts(paths, layout)
    visible = [a for a in figs["rollouts"].axes if a.get_visible()]
    assert len(visible) == 6 and len(figs["rollouts"].axes) == 10  # 2 rows of 5 panels, 4 hidden
    assert visible[0].get_title() == "task1: 1/2 reached"
    assert [line.get_color() for line in visible[0].lines] == ["tab:green", "tab:red"]
    assert len(visible[0].lines[1].get_xdata()) == 10  # the NaN tail of an ended episode is not drawn
    with pytest.raises(ValueError, match="at least one task"):
        plot_rollouts({}, layout)
    assert figs["curves"].axes[0].lines[0].get_ydata().tolist() == [3.0, 1.5]
    for name, fig in figs.items():
        path = save_figure(fig, tmp_path / f"{name}.png")
        assert path.stat().st_size > 5000 and path.read_bytes()[:4] == b"\x89PNG"


def test_dataset_coverage_counts_the_free_space_a_dataset_visits(tmp_path):
    from torchrl_ebm.viz import plot_dataset_coverage, save_figure

    layout = maze_layout("medium")
    free = layout.free_cells
    # one state at the centre of every free cell: each falls in one of its cell's 16 quarter-cell bins,
    # so 1/16 of the free-space bins are visited
    xy = np.array([layout.ij_to_xy(c) for c in free])
    terminals = np.zeros(len(free), dtype=bool)
    terminals[[2, len(free) - 1]] = True  # two episodes: 3 rows, then the rest
    fig = plot_dataset_coverage(xy, terminals, layout, episodes=2)
    panel_density, panel_episodes = fig.axes[:2]  # (then the colorbar)
    assert panel_density.get_title() == f"{len(free)} states, 2 episodes; 6% of the free-space bins visited"
    assert len(panel_episodes.lines) == 2 and "rows each" not in panel_episodes.get_title()  # unequal lengths
    assert save_figure(fig, tmp_path / "coverage.png").stat().st_size > 0
    with pytest.raises(ValueError, match="xy \\[R, 2\\] and terminals \\[R\\]"):
        plot_dataset_coverage(xy[:, :1], terminals, layout)
