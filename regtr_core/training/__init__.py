"""Training of REGTR models: run configs, the trainer, ``torchrun`` helpers, curves."""
from regtr_core.training.settings import RunConfig, TrainSettings, load_run_config, parse_run_config

__all__ = ["RunConfig", "TrainSettings", "load_run_config", "parse_run_config"]
