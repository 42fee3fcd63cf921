"""Experiments: configuration files, runs of several controllers on one task, results on disk,
summaries and the paper's figures."""

from ocr.experiments.config import ExperimentConfig, load_config, parse_config
from ocr.experiments.runner import ExperimentRun, run_experiment, save_experiment

__all__ = ["ExperimentConfig", "ExperimentRun", "load_config", "parse_config", "run_experiment",
           "save_experiment"]
