"""OGBench's per-task agent settings (task_settings.yaml): which fields they set, and that a run's own
fields always win."""
import pytest

from torchrl_ebm.agents import get_agent, merge_config


def test_rules_follow_ogbench_hyperparameters():
    gciql = get_agent("gciql")
    assert gciql.task_settings("pointmaze-medium-navigate") == {"loss.alpha": 0.003}
    assert gciql.task_settings("antmaze-large-navigate") == {"loss.alpha": 0.3}
    giant_stitch = gciql.task_settings("pointmaze-giant-stitch")
    assert giant_stitch["loss.discount"] == giant_stitch["value_goals.discount"] == 0.995
    assert giant_stitch["actor_goals.discount"] == 0.995
    assert (giant_stitch["actor_goals.p_trajectory"], giant_stitch["actor_goals.p_random"]) == (0.5, 0.5)
    explore = gciql.task_settings("antmaze-medium-explore")
    assert explore["loss.alpha"] == 0.01 and explore["actor_goals.p_random"] == 1.0
    assert get_agent("gcbc").task_settings("pointmaze-giant-stitch") == {}  # OGBench gives GCBC no overrides
    assert get_agent("gcivl").task_settings("pointmaze-medium-navigate") == {"loss.alpha": 10.0}
    hilp = get_agent("hilp").task_settings("pointmaze-giant-stitch")  # HILP has no actor goals
    assert hilp == {"loss.discount": 0.995, "loss.skill_discount": 0.995, "value_goals.discount": 0.995}
    assert get_agent("hilp").task_settings("pointmaze-medium-stitch") == {}
    assert get_agent("ebm").task_settings("pointmaze-giant-navigate") == {"value_goals.discount": 0.995}


def test_a_field_the_run_sets_wins_over_the_task_setting():
    cls = get_agent("gciql")
    cfg = merge_config(cls, {"loss": {"alpha": 0.1}}, task="pointmaze-giant-stitch")
    assert cfg.loss.alpha == 0.1 and cfg.loss.discount == 0.995 and cfg.actor_goals.p_random == 0.5
    assert merge_config(cls, {}, task=None).loss.alpha == 0.3  # no task: the agent's own defaults


def test_the_recipe_applies_settings_unless_turned_off(compose_cfg, tmp_path):
    from torchrl_ebm.trainers import OfflineTrainer

    on = OfflineTrainer(compose_cfg("train", ["agent=gcivl", "task=pointmaze-giant-navigate"]), tmp_path, progress=False)
    assert on.agent_cfg.loss.discount == 0.995 and on.task_settings["value_goals.discount"] == 0.995
    mine = OfflineTrainer(compose_cfg("train", ["agent=gcivl", "task=pointmaze-giant-navigate",
                                                "agent.loss.discount=0.98"]), tmp_path, progress=False)
    assert mine.agent_cfg.loss.discount == 0.98 and mine.agent_cfg.value_goals.discount == 0.995
    off = OfflineTrainer(compose_cfg("train", ["agent=gcivl", "task=pointmaze-giant-navigate", "task_settings=false"]),
                         tmp_path, progress=False)
    assert off.agent_cfg.loss.discount == 0.99 and off.task_settings == {}


def test_a_malformed_rule_is_named(monkeypatch, tmp_path):
    from torchrl_ebm.agents import registry
    from torchrl_ebm.errors import OGBenchInputError

    bad = tmp_path / "task_settings.yaml"
    bad.write_text("- tasks: ['*']\n  every: {discount: 0.9}\n")
    monkeypatch.setattr(registry, "__file__", str(bad))
    registry.task_setting_rules.cache_clear()
    try:
        with pytest.raises(OGBenchInputError, match="rule 0"):
            registry.task_setting_rules()
    finally:
        monkeypatch.undo()
        registry.task_setting_rules.cache_clear()


def test_a_goal_mixture_the_run_sets_is_kept_whole_and_awr_keeps_its_temperature():
    cls = get_agent("gciql")
    # the run's own actor goals on an explore dataset: none of the rule's probabilities leak in
    cfg = merge_config(cls, {"actor_goals": {"p_trajectory": 0.7, "p_random": 0.3}}, task="antmaze-medium-explore")
    assert (cfg.actor_goals.p_trajectory, cfg.actor_goals.p_random) == (0.7, 0.3)
    assert cfg.loss.alpha == 0.01  # the other rules still apply
    # OGBench's per-dataset alpha is DDPG+BC's weight: GCIQL's AWR variant keeps its temperature
    awr = merge_config(cls, {"loss": {"actor_loss": "awr"}}, task="pointmaze-medium-navigate")
    assert awr.loss.alpha == 0.3
