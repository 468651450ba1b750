import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage
from torchrl.envs import Transform

from torchrl_ebm.data import GoalConditionedReplayBuffer, GoalSampling, OGBenchExperienceReplay


def _toy_storage(lengths=(5, 7, 4)):
    n = sum(lengths)
    done = torch.zeros(n, 1, dtype=torch.bool)
    done[torch.tensor(lengths).cumsum(0) - 1] = True
    traj_id = torch.repeat_interleave(torch.arange(len(lengths)), torch.tensor(lengths))
    obs = torch.arange(n, dtype=torch.float32).unsqueeze(-1) * 10
    td = TensorDict(
        {"observation": obs, "traj_id": traj_id,
         "next": {"observation": obs + 10, "done": done, "truncated": done.clone(),
                  "terminated": torch.zeros_like(done)}},
        [n],
    )
    storage = LazyTensorStorage(n)
    storage.set(torch.arange(n), td)
    return storage, td


def test_keys_shapes_and_reward_semantics():
    torch.manual_seed(0)
    storage, td = _toy_storage()
    rb = GoalConditionedReplayBuffer(storage=storage, batch_size=512,
                                     value_goals=GoalSampling(0.3, 0.4, 0.3, geometric=True, discount=0.8))
    b = rb.sample()
    assert b["goal"].shape == (512, 1) and b["next", "goal"].shape == (512, 1) and b["actor_goal"].shape == (512, 1)
    # goals are the observations stored at the goal rows
    assert torch.equal(b["goal"], td["observation"][b["goal_index"]])
    assert torch.equal(b["actor_goal"], td["observation"][b["actor_goal_index"]])
    success = (b["goal_index"] == b["index"]).unsqueeze(-1)
    assert success.any() and (~success).any()
    assert torch.equal(b["next", "terminated"], success)
    assert torch.equal(b["next", "reward"], torch.where(success, 0.0, -1.0))
    assert torch.equal(b["next", "done"], success | b["next", "truncated"])
    # the input storage is not modified by relabelling
    assert not storage[:]["next", "terminated"].any()


def test_trajectory_goals_never_cross_trajectory_end():
    torch.manual_seed(1)
    storage, td = _toy_storage()
    spec = GoalSampling(0.0, 1.0, 0.0, geometric=True, discount=0.9)
    rb = GoalConditionedReplayBuffer(storage=storage, batch_size=2048, value_goals=spec,
                                     actor_goals=GoalSampling(0.0, 1.0, 0.0, geometric=False))
    b = rb.sample()
    for key in ("goal_index", "actor_goal_index"):
        assert torch.equal(td["traj_id"][b[key]], b["traj_id"])
        assert (b[key] >= b["index"]).all()


def test_custom_rewards_keys_and_no_actor_goal():
    storage, _ = _toy_storage()
    rb = GoalConditionedReplayBuffer(storage=storage, batch_size=64, actor_goals=None, goal_key="value_goal",
                                     reward_at_goal=1.0, reward_elsewhere=0.0,
                                     value_goals=GoalSampling(1.0, 0.0, 0.0))
    b = rb.sample()
    assert "actor_goal" not in b.keys() and "value_goal" in b.keys() and ("next", "value_goal") in b.keys(True)
    assert (b["next", "reward"] == 1.0).all() and b["next", "terminated"].all()


class _GoalSeen(Transform):
    def forward(self, td):
        td.set("goal_seen_by_transform", td["goal"] + 0)
        return td


def test_transforms_see_goals():
    storage, _ = _toy_storage()
    rb = GoalConditionedReplayBuffer(storage=storage, batch_size=8, transform=_GoalSeen())
    b = rb.sample()
    assert torch.equal(b["goal_seen_by_transform"], b["goal"])


def test_on_generated_dataset(small_navigate, data_dir, tmp_path):
    ds = OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=data_dir, root=tmp_path)
    torch.manual_seed(2)
    rb = GoalConditionedReplayBuffer(storage=ds.storage, batch_size=1024)
    b = rb.sample()
    traj = ds[:]["traj_id"]
    # value goals: 20% current, 50% same trajectory (future), 30% random over the dataset
    same_traj = traj[b["goal_index"]] == b["traj_id"]
    assert same_traj.float().mean() > 0.6
    # within a trajectory goals lie ahead, except random goals that happen to land in it (~1/20)
    assert (b["goal_index"][same_traj] >= b["index"][same_traj]).float().mean() > 0.95
    assert b["goal"].dtype == torch.float32


def test_target_offset_rows_and_capping():
    storage, td = _toy_storage((5, 7, 4))
    rb = GoalConditionedReplayBuffer(storage=storage, batch_size=4096, target_offset=3, actor_goals=None,
                                     value_goals=GoalSampling(0.0, 1.0, 0.0, geometric=True, discount=0.5))
    b = rb.sample()
    final = rb.final_index()[b["index"]]
    expected = torch.minimum(b["index"] + 2, final)
    ahead = b["goal_index"] > b["index"]
    expected = torch.where(ahead, torch.minimum(expected, b["goal_index"] - 1), expected)
    assert torch.equal(b["target_index"], expected)
    # the target is s_{t+k}: the next observation of row target_index, same trajectory, never past the goal
    assert torch.equal(b["target_observation"], td["next", "observation"][b["target_index"]])
    assert torch.equal(td["traj_id"][b["target_index"]], b["traj_id"])
    assert (b["target_index"][ahead] < b["goal_index"][ahead]).all()
    uncapped = GoalConditionedReplayBuffer(storage=storage, batch_size=512, target_offset=1, cap_target_at_goal=False)
    b = uncapped.sample()
    assert torch.equal(b["target_observation"], b["next", "observation"])  # k = 1 is the next observation
