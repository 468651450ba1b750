"""SeedStack: S seeds in one vmapped update follow exactly the numbers of S separate runs."""
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import SoftUpdate

from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, make_skill_critic, make_skill_value
from torchrl_ebm.objectives import HilbertRepresentationLoss, sample_unit_skills, SeedStack, SkillPolicyLoss

S, B, HIDDEN = 3, 16, (16, 16)


def make_losses(seed: int) -> nn.ModuleDict:
    torch.manual_seed(seed)
    enc = HilbertEncoder(2, latent_dim=8, num_cells=HIDDEN)
    hl = HilbertRepresentationLoss(enc)
    sl = SkillPolicyLoss(make_skill_actor(2, 8, 2, num_cells=HIDDEN), make_skill_critic(2, 8, 2, num_cells=HIDDEN),
                         make_skill_value(2, 8, num_cells=HIDDEN), enc, skills="from_batch")
    return nn.ModuleDict(dict(hilbert=hl, skill=sl, encoder=enc))  # the encoder is shared by both losses


def hilp_losses(box: nn.ModuleDict, batch: TensorDict) -> TensorDict:
    out = box["hilbert"](batch).update(box["skill"](batch))
    return out.select(*[k for k in out.keys() if k.startswith("loss_")])


def batches(step: int) -> TensorDict:
    g = torch.Generator().manual_seed(100 + step)
    return TensorDict({
        "observation": torch.randn(S, B, 2, generator=g), "goal": torch.randn(S, B, 2, generator=g),
        "action": torch.rand(S, B, 2, generator=g) * 2 - 1, "skill": sample_unit_skills(S * B, 8, generator=g).view(S, B, 8),
        "next": {"observation": torch.randn(S, B, 2, generator=g), "reward": -torch.ones(S, B, 1),
                 "terminated": torch.zeros(S, B, 1, dtype=torch.bool)},
    }, [S, B])


def test_stacked_seeds_equal_separate_runs():
    stack = SeedStack([make_losses(s) for s in range(S)], hilp_losses)
    opt = torch.optim.Adam(stack.parameters(), lr=1e-3)
    separate = [make_losses(s) for s in range(S)]
    opts = [torch.optim.Adam(list(b.parameters()), lr=1e-3) for b in separate]
    updaters = [[SoftUpdate(b["hilbert"], tau=0.05), SoftUpdate(b["skill"], tau=0.05)] for b in separate]
    for step in range(4):
        data = batches(step)
        opt.zero_grad()
        out = stack(data)
        sum(v.sum() for v in out.values()).backward()
        stack.soft_update(0.05)
        opt.step()
        for s in range(S):
            opts[s].zero_grad()
            ref = hilp_losses(separate[s], data[s])
            sum(ref.values()).backward()
            for u in updaters[s]:
                u.step()
            opts[s].step()
            for k in ref.keys():
                torch.testing.assert_close(out[k][s], ref[k], rtol=1e-5, atol=1e-6)
    for s in range(S):
        mine = stack.seed_params(s)
        theirs = TensorDict.from_module(separate[s])
        for key in theirs.keys(True, True):
            torch.testing.assert_close(mine.get(key), theirs.get(key), rtol=1e-4, atol=1e-6, msg=str(key))


def test_shared_tensors_are_tied_and_counted_once():
    stack = SeedStack([make_losses(s) for s in range(2)], hilp_losses)
    p = stack.seed_params(0)
    a = p.get(("hilbert", "encoder_network_params", "ensemble", "params", "0", "weight"))
    b = p.get(("encoder", "ensemble", "params", "0", "weight"))
    assert a.data_ptr() == b.data_ptr()
    separate = make_losses(0)
    assert sum(x.numel() for x in stack.parameters()) == 2 * sum(x.numel() for x in separate.parameters())


def test_load_into_a_single_seed_copy_and_bad_input():
    stack = SeedStack([make_losses(s) for s in range(2)], hilp_losses)
    with torch.no_grad():
        for x in stack.parameters():
            x.add_(1.0)
    fresh = stack.load_into(1, make_losses(7))
    torch.testing.assert_close(TensorDict.from_module(fresh).get(("encoder", "ensemble", "params", "0", "weight")),
                               stack.seed_params(1).get(("encoder", "ensemble", "params", "0", "weight")))
    with pytest.raises(ValueError, match="same parameters"):
        SeedStack([make_losses(0), nn.ModuleDict(dict(other=nn.Linear(2, 2)))], hilp_losses)


def test_randomness_inside_is_refused():
    def noisy(box, batch):
        return TensorDict(loss_x=(box["encoder"](batch["observation"]) + torch.randn(())).sum(), batch_size=[])
    stack = SeedStack([make_losses(s) for s in range(2)], noisy)
    with pytest.raises(RuntimeError, match="randomness"):
        stack(batches(0)[:2])
