"""CRL: the contrastive critic loss (a value by hand, invariance to the batch order, the critic's Q is the
logits' diagonal), gradients reaching exactly their networks, and the agent through the trainer."""
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torch import nn

from torchrl_ebm.agents import get_agent, load_agent
from torchrl_ebm.modules import BilinearCritic
from torchrl_ebm.objectives import ContrastiveCriticLoss
from torchrl_ebm.trainers import train


class _HandCritic(TensorDictModuleBase):
    """phi(s, a) = s_x, psi(g) = g_x (d = 1, one member)."""

    in_keys = ["observation", "action", "goal"]
    out_keys = ["state_action_value", "phi", "psi"]

    def __init__(self):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, td):
        phi, psi = self.scale * td["observation"][..., :1], td["goal"][..., :1]
        return TensorDict({"phi": phi.unsqueeze(0), "psi": psi.unsqueeze(0),
                           "state_action_value": (phi * psi).unsqueeze(0)}, [1, *td.batch_size])


def _softplus(x):
    return math.log1p(math.exp(x))


def test_contrastive_loss_by_hand():
    # phi = (1, 0), psi = (2, 1): logits [[2, 1], [0, 0]]; positives on the diagonal
    td = TensorDict(observation=torch.tensor([[1.0, 5.0], [0.0, 5.0]]), action=torch.zeros(2, 2),
                    goal=torch.tensor([[2.0, 0.0], [1.0, 0.0]]), batch_size=[2])
    out = ContrastiveCriticLoss(_HandCritic())(td)
    want = (_softplus(-2.0) + _softplus(1.0) + _softplus(0.0) + _softplus(-0.0)) / 4
    assert out["loss_critic"].item() == pytest.approx(want, rel=1e-6)
    assert out["critic/logits_pos"].item() == pytest.approx(1.0) and out["critic/logits_neg"].item() == 0.5
    assert out["critic/categorical_accuracy"].item() == 0.5  # row 1's logits tie: argmax picks column 0


def test_the_loss_ignores_the_batch_order_and_q_is_the_logits_diagonal():
    torch.manual_seed(0)
    critic = BilinearCritic(2, 2, num_cells=(16,), latent_dim=8)
    td = TensorDict(observation=torch.randn(7, 2), action=torch.rand(7, 2), goal=torch.randn(7, 2), batch_size=[7])
    loss = ContrastiveCriticLoss(critic)
    perm = torch.randperm(7)
    torch.testing.assert_close(loss(td)["loss_critic"], loss(td[perm])["loss_critic"])
    out = critic(td)
    logits = torch.einsum("eik,ejk->eij", out["phi"], out["psi"]) / math.sqrt(8)
    torch.testing.assert_close(out["state_action_value"].squeeze(-1), torch.diagonal(logits, dim1=1, dim2=2))


def test_each_loss_trains_only_its_network():
    cls = get_agent("crl")
    agent = cls(cls.make_config({"model": {"hidden": [16], "latent_dim": 8}}), "pointmaze-medium-navigate")
    g = torch.Generator().manual_seed(0)
    b = 16
    td = TensorDict({"observation": torch.randn(b, 2, generator=g), "goal": torch.randn(b, 2, generator=g),
                     "actor_goal": torch.randn(b, 2, generator=g), "action": torch.rand(b, 2, generator=g) * 2 - 1},
                    [b])
    for term, owner in (("loss_critic", agent.critic), ("loss_actor", agent.actor)):
        agent.zero_grad(set_to_none=True)
        agent.loss(td)[term].backward()
        owned = {id(p) for p in owner.parameters()}
        for p in agent.parameters():
            touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
            assert touched == (id(p) in owned), term


def test_the_agent_trains(small_navigate, compose_cfg, data_dir, tmp_path):
    common = ["agent=crl", "size=tiny", "agent.model.latent_dim=8", "train.steps=8", "train.val_interval=4",
              "train.val_batches=1", "eval.episodes_per_task=1", "eval.max_episode_steps=5", "logger.backend=",
              f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    res = train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "one", progress=False)
    assert set(res["final"]) == {"crl"} and res["task_settings"] == {"loss.alpha": 0.03}
    assert load_agent(tmp_path / "one" / "crl_model.pt").step == 8
