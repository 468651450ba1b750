import math

import pytest
import torch

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.data import future_indices, geometric_offsets, GoalSampling, sample_goal_indices, trajectory_final_index


def _two_trajectories(lengths=(4, 3)):
    end = torch.zeros(sum(lengths), dtype=torch.bool)
    end[torch.tensor(lengths).cumsum(0) - 1] = True
    return end


def test_final_index_hand_example():
    end = _two_trajectories((4, 3))
    assert trajectory_final_index(end).tolist() == [3, 3, 3, 3, 6, 6, 6]
    # an unfinished last trajectory ends at the last row
    assert trajectory_final_index(torch.tensor([0, 1, 0, 0]).bool()).tolist() == [1, 1, 3, 3]


def test_geometric_mean_matches_one_over_one_minus_gamma():
    g = torch.Generator().manual_seed(0)
    for gamma in (0.9, 0.99):
        k = geometric_offsets(400_000, gamma, generator=g).double()
        assert k.min() >= 1
        mean, sd = 1 / (1 - gamma), math.sqrt(gamma) / (1 - gamma)
        assert abs(k.mean().item() - mean) < 5 * sd / math.sqrt(k.numel())
        # P(K = 1) = 1 - gamma
        assert abs((k == 1).double().mean().item() - (1 - gamma)) < 0.003


def test_future_goal_is_capped_at_trajectory_end():
    g = torch.Generator().manual_seed(1)
    end = _two_trajectories((50, 30))
    final = trajectory_final_index(end)
    idx = torch.randint(80, (20_000,), generator=g)
    for geometric in (True, False):
        goal = future_indices(idx, final[idx], geometric=geometric, discount=0.9, generator=g)
        assert (goal <= final[idx]).all()
        not_last = idx < final[idx]
        assert (goal[not_last] > idx[not_last]).all()
        assert (goal[~not_last] == idx[~not_last]).all()


def test_uniform_future_is_uniform():
    g = torch.Generator().manual_seed(2)
    idx = torch.zeros(200_000, dtype=torch.long)
    final = torch.full_like(idx, 10)
    goal = future_indices(idx, final, geometric=False, generator=g)
    counts = torch.bincount(goal, minlength=11).double() / goal.numel()
    assert counts[0] == 0
    # OGBench's round(lo * d + final * (1 - d)) is uniform on (1, 10] before rounding:
    # 1/9 on interior offsets, half of that on the two end points
    interior = counts[2:10]
    assert torch.allclose(interior, torch.full_like(interior, 1 / 9), atol=0.004)
    assert abs(counts[1].item() - 1 / 18) < 0.004 and abs(counts[10].item() - 1 / 18) < 0.004


def test_mixture_probabilities():
    g = torch.Generator().manual_seed(3)
    n_rows = 100_000
    end = torch.zeros(n_rows, dtype=torch.bool)
    end[999::1000] = True
    final = trajectory_final_index(end)
    idx = torch.randint(n_rows, (200_000,), generator=g)
    spec = GoalSampling(p_current=0.2, p_trajectory=0.5, p_random=0.3, geometric=True)
    goal = sample_goal_indices(idx, final[idx], n_rows, spec, generator=g)
    same = goal == idx
    in_future = (goal > idx) & (goal <= final[idx])
    # current: 0.2 (+ tiny chance that a random goal equals idx); trajectory: 0.5; random: 0.3
    assert abs(same.double().mean().item() - 0.2) < 0.005
    assert abs(in_future.double().mean().item() - 0.5) < 0.01  # random goals land in own future w.p. ~0.5%
    assert abs((~same & ~in_future).double().mean().item() - 0.3) < 0.01


def test_p_current_one_always_current():
    idx = torch.arange(10)
    goal = sample_goal_indices(idx, idx + 5, 20, GoalSampling(p_current=1.0, p_trajectory=0.0, p_random=0.0))
    assert torch.equal(goal, idx)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"p_current": 0.5, "p_trajectory": 0.6, "p_random": 0.0}, "sum to 1"),
        ({"p_current": -0.1, "p_trajectory": 1.1, "p_random": 0.0}, "p_current"),
        ({"discount": 1.0}, "discount"),
    ],
)
def test_bad_goal_sampling(kwargs, match):
    with pytest.raises(OGBenchInputError, match=match):
        GoalSampling(**kwargs)
