import pytest
import torch
from torchrl.objectives import SoftUpdate

from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, make_skill_critic, make_skill_value
from torchrl_ebm.objectives import ForeachSoftUpdate, HilbertRepresentationLoss, SkillPolicyLoss


def _losses(seed: int):
    torch.manual_seed(seed)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
    skill = SkillPolicyLoss(make_skill_actor(2, 4, 2, num_cells=(8,)), make_skill_critic(2, 4, 2, num_cells=(8,)),
                            make_skill_value(2, 4, num_cells=(8,)), enc)
    return HilbertRepresentationLoss(enc), skill


def _perturb_online(loss, seed):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name in ("encoder_network_params", "qvalue_network_params"):
            if hasattr(loss, name):
                for p in getattr(loss, name).values(True, True):
                    p.add_(torch.randn(p.shape, generator=g))


@pytest.mark.parametrize("tau", [0.005, 0.5])
def test_foreach_soft_update_equals_torchrl_soft_update(tau):
    ours, theirs = _losses(0), _losses(0)
    ours_up = [ForeachSoftUpdate(loss, tau=tau) for loss in ours]
    key = ("ensemble", "params", "0", "weight")
    initial_target = ours[0].target_encoder_network_params.get(key).clone()
    theirs_up = [SoftUpdate(loss, tau=tau) for loss in theirs]
    for step in range(3):
        for i, (a, b) in enumerate(zip(ours, theirs)):
            _perturb_online(a, 10 * step + i)
            _perturb_online(b, 10 * step + i)
        for u in ours_up + theirs_up:
            u.step()
    for a, b in zip(ours, theirs):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys()
        moved = 0
        for k in sa:
            torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=1e-6, msg=k)
            moved += k.startswith("target_")
        assert moved > 0
    # the targets did move towards the online parameters
    target = ours[0].target_encoder_network_params.get(key)
    online = ours[0].encoder_network_params.get(key)
    assert not torch.allclose(target, online) and not torch.allclose(target, initial_target)


def test_foreach_soft_update_checks_like_torchrl():
    hilbert, _ = _losses(0)
    with pytest.raises(ValueError, match="only one"):
        ForeachSoftUpdate(hilbert, tau=0.1, eps=0.9)
    up = ForeachSoftUpdate(hilbert, eps=0.9)
    up.initialized = False
    with pytest.raises(RuntimeError, match="initialized"):
        up.step()
