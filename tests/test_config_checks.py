"""Bad config values get an error naming the key, the value and what is allowed, before anything is written."""
import pytest

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.trainers import OfflineTrainer


@pytest.mark.parametrize("override, message", [
    ("train.steps=-5", r"train.steps=-5: expected a value in >= 1"),
    ("train.batch_size=0", r"train.batch_size=0: expected a value in >= 1"),
    ("train.steps=abc", r"train.steps='abc': expected an integer"),
    ("eval.episodes_per_task=0", r"eval.episodes_per_task=0"),
    ("train.val_interval=-1", r"train.val_interval=-1"),
    ("threads=0", r"threads=0"),
    ("agent.model.latent_dim=0", r"agent.model.latent_dim=0: expected a value in >= 1"),
    ("agent.optim.lr=-1", r"agent.optim.lr=-1: expected a value in > 0"),
    ("agent.loss.discount=1.5", r"agent.loss.discount=1.5: expected a value in \(0, 1\]"),
    ("agent.loss.hilbert_expectile=1.0", r"hilbert_expectile=1.0: expected a value in \(0, 1\)"),
    ("agent.model.hidden=[64,0]", r"agent.model.hidden=0"),
    ("agent.model.hidden=[]", r"agent.model.hidden=\[\]: expected a non-empty list"),
    ("agent.optim.lr=nan", r"agent.optim.lr=nan: expected a finite number"),
])
def test_bad_values_are_refused_by_name_and_nothing_is_written(compose_cfg, tmp_path, override, message):
    run = tmp_path / "run"
    with pytest.raises(OGBenchInputError, match=message):
        OfflineTrainer(compose_cfg("train", ["agent=hilp", override]), run, progress=False)
    assert not run.exists()


@pytest.mark.parametrize("agent, override, message", [
    ("gciql", "agent.loss.alpha=-0.1", r"agent.loss.alpha=-0.1"),
    ("hiql", "agent.model.rep_dim=0", r"agent.model.rep_dim=0"),
    ("qrl", "agent.loss.eps=0", r"agent.loss.eps=0"),
    ("crl", "agent.value_goals.p_random=2", r"agent.value_goals.p_random=2"),
])
def test_every_agent_is_checked(compose_cfg, tmp_path, agent, override, message):
    with pytest.raises(OGBenchInputError, match=message):
        OfflineTrainer(compose_cfg("train", [f"agent={agent}", override]), tmp_path / "run", progress=False)


def test_the_defaults_pass(compose_cfg, tmp_path):
    for agent in ("hilp", "gcbc", "gcivl", "gciql", "crl", "hiql", "qrl"):
        OfflineTrainer(compose_cfg("train", [f"agent={agent}"]), tmp_path / agent, progress=False)
