# Per-task agent settings: OGBench's impls/hyperparameters.sh as data (its per-dataset flags), read by
# Agent.task_settings(task) when a run's task is known (train.yaml: task_settings: true).
#
# Each rule names task patterns (fnmatch on the task name) and settings, either for every agent
# (`all`) or per agent (`agents`). A setting is a name an agent maps onto its own config fields
# (Agent.task_setting_fields: e.g. `discount` -> loss.discount, value_goals.discount, ...); an agent
# that does not map a setting ignores it (GCBC maps none: OGBench gives it no overrides). Later rules
# win. A field the run sets itself (to anything but its default) is never changed by a rule.
- tasks: ["pointmaze-*"]
  agents:
    gcivl: {alpha: 10.0}
    gciql: {alpha: 0.003}
    qrl: {alpha: 0.0003}
    crl: {alpha: 0.03}
    hiql: {alpha: 3.0}        # HIQL: high- and low-level AWR temperatures
- tasks: ["antmaze-*"]
  agents:
    gcivl: {alpha: 10.0}
    gciql: {alpha: 0.3}
    qrl: {alpha: 0.003}
    crl: {alpha: 0.1}
    hiql: {alpha: 3.0}
- tasks: ["antmaze-*-explore"]
  agents:
    gciql: {alpha: 0.01}
    qrl: {alpha: 0.001}
    crl: {alpha: 0.003}
    hiql: {alpha: 10.0}
- tasks: ["*-giant-*"]         # longer horizons: gamma 0.995 (also the geometric goal offsets)
  all: {discount: 0.995}
- tasks: ["*-stitch"]          # OGBench's "stitch actor": half of the actor goals from anywhere
  all: {actor_goals: {p_current: 0.0, p_trajectory: 0.5, p_random: 0.5}}
- tasks: ["*-explore"]         # "explore actor": every actor goal from anywhere
  all: {actor_goals: {p_current: 0.0, p_trajectory: 0.0, p_random: 1.0}}
