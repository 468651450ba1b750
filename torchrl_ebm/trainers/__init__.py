"""The offline trainer (any registered agent, one seed or a vmapped seed stack) and run setup."""
from torchrl_ebm.trainers.offline import evaluate_agent, flat_evaluation, model_file, OfflineTrainer, train
from torchrl_ebm.trainers.runtime import autocast, log_metrics, MetricMeans, PRECISIONS, resolve_device, \
    seed_everything, set_threads

__all__ = ["OfflineTrainer", "train", "evaluate_agent", "flat_evaluation", "model_file", "autocast",
           "resolve_device", "seed_everything", "set_threads", "MetricMeans", "log_metrics", "PRECISIONS"]
