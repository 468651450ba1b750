"""publish_dir: committed results a sweep continues from (torchrl_ebm.trainers.publish)."""
import json

import pytest

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.trainers import train
from torchrl_ebm.trainers.publish import comparable_config, config_differences


def _common(data_dir, tmp_path):
    return ["agent=gcbc", "size=tiny", "train.steps=6", "train.val_interval=0", "eval.episodes_per_task=1",
            "eval.max_episode_steps=5", "logger.backend=", f"data.data_dir={data_dir}",
            f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false", f"publish_dir={tmp_path / 'pub'}"]


def test_a_published_training_run_is_not_redone(small_navigate, compose_cfg, data_dir, tmp_path):
    common = _common(data_dir, tmp_path)
    first = train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "a", progress=False)
    pub = tmp_path / "pub" / "gcbc" / "pointmaze-medium-navigate" / "tiny" / "seed1" / "results.json"
    assert json.loads(pub.read_text()) == json.loads((tmp_path / "a" / "results.json").read_text())
    # the same run elsewhere (another machine, a fresh clone): the published results, no training
    again = train(compose_cfg("train", [*common, "seed=1", "threads=1"]), tmp_path / "b", progress=False)
    assert again["final"] == first["final"] and not (tmp_path / "b").exists()
    with pytest.raises(OGBenchInputError, match=r"other settings.*train\.steps: 6 != 7"):
        train(compose_cfg("train", [*common, "seed=1", "train.steps=7"]), tmp_path / "c", progress=False)
    # a seed stack with one seed unpublished trains (both seeds) and publishes both; the stack of the
    # published seeds is then not redone
    with pytest.raises(OGBenchInputError, match=r"seed1/results.json.*train\.steps: 6 != 7"):  # seed 2 is missing
        train(compose_cfg("train", [*common, "seeds=[1,2]", "train.steps=7"]), tmp_path / "c", progress=False)
    stack = train(compose_cfg("train", [*common, "seeds=[1,2]"]), tmp_path / "d", progress=False)
    assert set(stack) == {1, 2} and (pub.parents[1] / "seed2" / "results.json").exists()
    assert train(compose_cfg("train", [*common, "seeds=[1,2]"]), tmp_path / "e", progress=False).keys() == {1, 2}
    assert not (tmp_path / "e").exists()
    pub.write_text("{not json")
    with pytest.raises(OGBenchInputError, match="results.json is not valid JSON"):
        train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "f", progress=False)


def test_comparison_ignores_machine_fields_only():
    a = {"seed": 0, "threads": 2, "seeds": [0, 1], "data": {"data_dir": "/a", "cache_dir": "/c"},
         "agent": {"hilp_checkpoint": "/a/hilp_model.pt", "loss": {"alpha": 0.3}}, "train": {"resume": True}}
    b = {"seed": 0, "threads": None, "seeds": None, "data": {"data_dir": "/b"},
         "agent": {"hilp_checkpoint": "/b/hilp_model.pt", "loss": {"alpha": 0.3}}, "train": {"resume": False}}
    assert comparable_config(a, ("hilp_checkpoint",)) == comparable_config(b, ("hilp_checkpoint",))
    b["agent"]["loss"]["alpha"] = 0.03
    assert config_differences(comparable_config(a), comparable_config(b)) == [
        "agent.hilp_checkpoint: /a/hilp_model.pt != /b/hilp_model.pt", "agent.loss.alpha: 0.3 != 0.03"]
    assert a["threads"] == 2  # the input is left alone


def test_a_field_added_later_with_a_null_default_keeps_published_runs_comparable(tmp_path):
    from torchrl_ebm.trainers.publish import check_published, fill_added_fields

    recorded = {"seed": 0, "agent": {"loss": {"tau": 0.005}}}  # published before agent.loss.skill_tau existed
    now = {"seed": 0, "agent": {"loss": {"tau": 0.005, "skill_tau": None}}}
    check_published(tmp_path / "results.json", now, recorded)  # null: "as before": the same run
    assert recorded == {"seed": 0, "agent": {"loss": {"tau": 0.005}}}  # left alone
    with pytest.raises(OGBenchInputError, match=r"agent\.loss\.skill_tau: \(absent\) != 0\.02"):
        check_published(tmp_path / "results.json", {"seed": 0, "agent": {"loss": {"tau": 0.005, "skill_tau": 0.02}}},
                        recorded)
    # a field the published run had and the code no longer has is still a difference, and so is a null one
    # that the recorded run set
    with pytest.raises(OGBenchInputError, match=r"agent\.loss\.tau: 0\.005 != \(absent\)"):
        check_published(tmp_path / "results.json", {"seed": 0, "agent": {"loss": {}}}, recorded)
    with pytest.raises(OGBenchInputError, match=r"agent\.loss\.skill_tau: 0\.02 != None"):
        check_published(tmp_path / "results.json", now, {"seed": 0, "agent": {"loss": {"tau": 0.005, "skill_tau": 0.02}}})
    assert fill_added_fields({"a": 1}, {"a": 1, "b": {"c": None}}) == {"a": 1}  # only null leaves are filled
