"""Online fine-tuning under torchrl's Trainer: the planner's own rollouts train the skill actor and the energy,
the encoder stays frozen, and HILP's target update runs before the optimizer step (towards the pre-update
critic), as offline."""
import torch
from tensordict import TensorDict

from torchrl_ebm.trainers.online import make_online_trainer
from torchrl_ebm.trainers.pipeline import run_pipeline


def test_fine_tuning_trains_actor_and_energy_and_keeps_hilps_target_order(compose_cfg, compose_train, tmp_path):
    cfg = compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}",
                                         "with_agents.ebm=[]"])  # an energy model to fine-tune: the default one
    run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    trainer, agent = make_online_trainer(tmp_path / "run" / "ebm" / "ebm_model.pt", frames_per_batch=20,
                                         total_frames=20, optim_steps_per_batch=1, batch_size=16, buffer_size=100,
                                         max_episode_steps=10, log_dir=tmp_path / "logs")
    hilp = agent.hilp
    before = {name: TensorDict.from_module(m).clone() for name, m in
              (("encoder", hilp.encoder), ("actor", hilp.actor), ("energy", agent.energy))}
    online = hilp.skill_loss.qvalue_network_params.clone()
    target = hilp.skill_loss.target_qvalue_network_params.clone()
    trainer.train()
    after = {name: TensorDict.from_module(m) for name, m in
             (("encoder", hilp.encoder), ("actor", hilp.actor), ("energy", agent.energy))}
    assert (after["encoder"] == before["encoder"]).all()  # frozen
    assert not (after["actor"] == before["actor"]).all() and not (after["energy"] == before["energy"]).all()
    tau = 1 - hilp.target_updaters[1].eps
    # one optimizer step: the target moved towards the critic the loss was computed with (pre-update)
    want = target.apply(lambda t, o: t * (1 - tau) + o * tau, online)
    got = hilp.skill_loss.target_qvalue_network_params
    for key, value in want.items(True, True):
        torch.testing.assert_close(got.get(key), value)
    assert not (hilp.skill_loss.qvalue_network_params == online).all()
    assert (tmp_path / "logs").exists()
