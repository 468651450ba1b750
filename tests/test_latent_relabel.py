import pytest
import torch
from tensordict import TensorDict

from torchrl_ebm.data import value_guided_subgoal, ValueGuidedRelabel


def chain(n=101):
    """Latents of states 0..n-1 on a line, one unit apart (distance = steps)."""
    return torch.arange(n, dtype=torch.float32).unsqueeze(-1)


def test_subgoal_hand_computed_on_a_chain():
    # goal 100 from 0: midpoints 50 -> 25 -> mean(12, 13) = 12.5 (the first within radius 20)
    sub = value_guided_subgoal(torch.zeros(1, 1), torch.full((1, 1), 100.0), chain(), radius=20.0, num_knns=2)
    assert sub.item() == pytest.approx(12.5)
    # one recursion suffices for goal 30 with radius 20: mean(15, 15 +- 1 tie) is within 0.5 of 15
    sub = value_guided_subgoal(torch.zeros(1, 1), torch.full((1, 1), 30.0), chain(), radius=20.0, num_knns=1)
    assert abs(sub.item() - 15.0) <= 0.5


def test_subgoal_keeps_near_goals_and_respects_max_recursions():
    z0 = torch.tensor([[0.0], [0.0]])
    goal = torch.tensor([[7.0], [100.0]])
    sub = value_guided_subgoal(z0, goal, chain(), radius=10.0, num_knns=2)
    assert sub[0].item() == 7.0  # already within the radius: its own subgoal
    assert 0 < sub[1].item() <= 10.0
    capped = value_guided_subgoal(z0, goal, chain(), radius=10.0, num_knns=2, max_recursions=1)
    assert capped[1].item() == pytest.approx(50.0, abs=0.5)


def test_subgoal_makes_progress_through_the_data_only():
    # an L-shaped corridor of candidates: the straight line from one end to the other is not in the data
    leg1 = torch.stack([torch.arange(0, 21.0), torch.zeros(21)], -1)
    leg2 = torch.stack([torch.full((20,), 20.0), torch.arange(1, 21.0)], -1)
    cands = torch.cat([leg1, leg2])
    start, goal = torch.tensor([[0.0, 0.0]]), torch.tensor([[20.0, 20.0]])
    sub = value_guided_subgoal(start, goal, cands, radius=12.0, num_knns=1)
    assert (sub - start).norm() <= 12.0
    assert (sub - goal).norm() < (start - goal).norm()
    assert torch.cdist(sub, cands).min() == 0  # a data state, not the straight-line point


def test_relabel_rows_and_keys():
    torch.manual_seed(0)
    cands = chain()
    td = TensorDict({"latent": torch.zeros(4000, 1), "goal_latent": torch.full((4000, 1), -1.0),
                     "target_latent": torch.full((4000, 1), -2.0)}, [4000])
    out = ValueGuidedRelabel(cands, p_random=0.5, radius=20.0, num_knns=2)(td.clone())
    mask = out["relabelled"]
    assert mask.dtype == torch.bool and abs(mask.float().mean().item() - 0.5) < 0.03
    # untouched rows keep their goals and targets; relabelled rows get candidate goals and close targets
    assert (out["goal_latent"][~mask] == -1).all() and (out["target_latent"][~mask] == -2).all()
    goals, targets = out["goal_latent"][mask], out["target_latent"][mask]
    assert torch.isin(goals, cands).all()
    assert (targets.abs() <= 20.0).all() and (targets >= 0).all()
    near = goals.squeeze(-1) <= 20.0
    assert torch.equal(targets[near], goals[near])


def test_relabel_off_and_bad_arguments():
    td = TensorDict({"latent": torch.zeros(8, 1), "goal_latent": torch.ones(8, 1), "target_latent": torch.ones(8, 1)},
                    [8])
    out = ValueGuidedRelabel(chain(), p_random=0.0, radius=5.0)(td.clone())
    assert not out["relabelled"].any() and (out["goal_latent"] == 1).all()
    with pytest.raises(ValueError, match="p_random"):
        ValueGuidedRelabel(chain(), p_random=1.5, radius=5.0)
    with pytest.raises(ValueError, match="radius"):
        ValueGuidedRelabel(chain(), radius=0.0)
    with pytest.raises(ValueError, match="candidate_latents"):
        ValueGuidedRelabel(torch.zeros(0, 2), radius=1.0)


def test_relabel_is_reproducible_with_a_generator():
    td = TensorDict({"latent": torch.zeros(64, 1), "goal_latent": torch.ones(64, 1), "target_latent": torch.ones(64, 1)},
                    [64])
    a = ValueGuidedRelabel(chain(), radius=5.0, generator=torch.Generator().manual_seed(3))(td.clone())
    b = ValueGuidedRelabel(chain(), radius=5.0, generator=torch.Generator().manual_seed(3))(td.clone())
    assert torch.equal(a["goal_latent"], b["goal_latent"]) and torch.equal(a["target_latent"], b["target_latent"])
