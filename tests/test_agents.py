"""The agent registry: a new agent is one file plus one config, trained, saved, loaded and evaluated by the
same trainer and recipes with nothing else edited."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.agents import EBMAgent, get_agent, HILPAgent, list_agents, load_agent, method_names, merge_config

RECIPES = Path(__file__).resolve().parents[1] / "recipes"

TOY_AGENT = '''
"""A toy goal-conditioned behaviour cloner: the whole agent in one file."""
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import MLP

from torchrl_ebm.agents import Agent, register_agent


class GoalConditionedMean(torch.nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, observation, goal):
        return self.net(torch.cat([observation, goal], -1)).clamp(-1.0, 1.0)


@register_agent
class ToyAgent(Agent):
    name = "toy"
    method_names = {"toy": "Toy GCBC"}
    stackable = True

    @classmethod
    def default_config(cls):
        return {
            "name": "toy",
            "value_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "hidden": [16],    # MLP widths
            "lr": 1.0e-3,      # Adam step size
        }

    def __init__(self, config, task, *, data=None, device="cpu"):
        super().__init__(config, task)
        ob, act = self.task.observation_dim, self.task.action_dim
        self.mean = GoalConditionedMean(MLP(in_features=2 * ob, out_features=act, num_cells=list(config.hidden)))

    def loss(self, batch):
        pred = self.mean(batch["observation"], batch["actor_goal"])
        return TensorDict({"loss_bc": ((pred - batch["action"]) ** 2).sum(-1).mean()}, [])

    def make_optimizer(self, params=None):  # (the default reads config.optim.lr; this config has `lr`)
        return torch.optim.Adam(list(self.parameters() if params is None else params), lr=self.config.lr)

    def policies(self, data, names=None):
        for name in names or ["toy"]:
            yield name, TensorDictModule(self.mean, in_keys=["observation", "goal"], out_keys=["action"])
'''


def toy_files(root: Path) -> Path:
    """Writes the toy agent's two files (the agent, its recipe config) under ``root``; returns the config dir."""
    (root / "config" / "agent").mkdir(parents=True)
    (root / "toy_agent.py").write_text(TOY_AGENT)
    (root / "config" / "agent" / "toy.yaml").write_text(textwrap.dedent(f"""\
        # @package _global_
        agent:
          name: toy
          module: {root / 'toy_agent.py'}
          value_goals: {{p_current: 0.0, p_trajectory: 1.0, p_random: 0.0, geometric: false, discount: 0.99}}
          actor_goals: {{p_current: 0.0, p_trajectory: 1.0, p_random: 0.0, geometric: false, discount: 0.99}}
          hidden: ${{size.hidden}}
          lr: 1.0e-3
        """))
    return root / "config"


def recipe(name: str, *args: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, str(RECIPES / name), *args], capture_output=True, text=True, cwd=cwd)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_a_new_agent_is_one_file_and_one_config(small_navigate, data_dir, tmp_path):
    config_dir = toy_files(tmp_path / "plugin")
    run = tmp_path / "run"
    recipe("train.py", "agent=toy", f"hydra.searchpath=[file://{config_dir}]", "size=tiny", "train.steps=30",
           "train.val_interval=10", "train.log_interval=10", "eval.episodes_per_task=1", "eval.max_episode_steps=10",
           f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false",
           f"hydra.run.dir={run}", cwd=tmp_path)
    results = json.loads((run / "results.json").read_text())
    assert results["agent"] == "toy" and results["steps"] == 30 and set(results["final"]) == {"toy"}
    losses = [float(r.split(",")[-1]) for r in (run / "logs" / "scalars" / "loss_bc.csv").read_text().split()]
    assert len(losses) == 3 and losses[-1] < losses[0]  # it learns
    # loaded from its model file alone: the file names the agent and where it is defined
    agent = load_agent(run / "toy_model.pt")
    assert type(agent).__name__ == "ToyAgent" and agent.step == 30 and list(agent.config.hidden) == [32, 32]
    assert "toy" in list_agents() and method_names()["toy"] == "Toy GCBC"
    out = recipe("evaluate.py", f"checkpoint={run / 'toy_model.pt'}", "episodes_per_task=2", "max_episode_steps=10",
                 f"output={tmp_path / 'eval.json'}", cwd=tmp_path)
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert saved["agent"] == "toy" and saved["policy"] == "toy" and '"overall"' in out
    out = recipe("evaluate.py", f"checkpoint={run / 'toy_model.pt'}", "extras=true", "episodes_per_task=0",
                 f"output={tmp_path / 'extras.json'}", cwd=tmp_path)  # its measurements alone: none for this agent
    assert json.loads(out)["extras"] == [] and json.loads((tmp_path / "extras.json").read_text())["extras"] == {}
    # and several seeds in one vmapped run, through the same trainer
    recipe("train.py", "agent=toy", f"hydra.searchpath=[file://{config_dir}]", "size=tiny", "train.steps=5",
           "train.val_interval=0", "eval.episodes_per_task=1", "eval.max_episode_steps=5", "seeds=[0,1]",
           f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false",
           f"hydra.run.dir={tmp_path / 'seeds'}", "logger.backend=", cwd=tmp_path)
    for s in (0, 1):
        assert json.loads((tmp_path / "seeds" / f"seed{s}" / "results.json").read_text())["seed"] == s


def test_registry_lookup_and_config_merging():
    assert get_agent("hilp") is HILPAgent and get_agent("ebm") is EBMAgent
    assert {"hilp", "ebm"} <= set(list_agents())
    assert method_names()["hilp_plan"] == "HILP-Plan"
    with pytest.raises(OGBenchInputError, match="unknown agent 'gcbcx'"):
        get_agent("gcbcx")
    with pytest.raises(OGBenchInputError, match="file not found"):
        get_agent("gcbcx", module="/nope/agent.py")
    cfg = merge_config(HILPAgent, {"loss": {"tau": 0.01}})
    assert cfg.loss.tau == 0.01 and cfg.loss.discount == 0.99 and cfg.model.latent_dim == 32
    with pytest.raises(OGBenchInputError, match="taus"):
        merge_config(HILPAgent, {"loss": {"taus": 0.01}})


def test_save_and_load_round_trip_and_bad_files(tmp_path):
    from torchrl_ebm.agents import save_agent

    agent = HILPAgent(HILPAgent.make_config({"model": {"hidden": [8]}}), "pointmaze-medium-navigate")
    save_agent(tmp_path / "a.pt", agent, step=7)
    loaded = load_agent(tmp_path / "a.pt")
    assert loaded.step == 7 and OmegaConf.to_container(loaded.config) == OmegaConf.to_container(agent.config)
    for k, v in agent.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[k], v)
    torch.save({"encoder": {}}, tmp_path / "old.pt")
    with pytest.raises(OGBenchInputError, match="not an agent model file"):
        load_agent(tmp_path / "old.pt")
    # a policy reads observation and goal and writes an action in [-1, 1]-sized shapes
    from tensordict import TensorDict

    td = loaded.policy()(TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), batch_size=[3]))
    assert td["action"].shape == (3, 2)


def test_an_agent_without_its_loss_cannot_be_built():
    from torchrl_ebm.agents import Agent

    class Incomplete(Agent):
        name = "incomplete"

        def policies(self, data, names=None):
            return iter(())

    with pytest.raises(TypeError, match="loss"):
        Incomplete(OmegaConf.create({"name": "incomplete"}), "pointmaze-medium-navigate")
