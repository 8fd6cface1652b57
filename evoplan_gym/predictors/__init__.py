"""Predictors that make an env shieldable without hand-writing ``predict_signals``.

- :class:`SnapshotPredictor`: a wrapper that copies the simulator and steps the copy, for any env
  whose state can be copied (most pure-Python simulators, e.g. highway-env);
- :func:`highway_signals`: the signal extractor for stock highway-env envs;
- :class:`LearnedPredictor`: for envs that cannot be copied, an MLP fitted to rollouts
  (:func:`fit_signal_model`; ``evoplan fit-predictor``), collected (:func:`collect_rollouts`)
  or logged (:func:`load_rollouts`);
- :func:`measure_prediction_error`: how far any env's predictor is from what stepping reports.
"""

from evoplan_gym.predictors.error import PredictionErrorReport, measure_prediction_error
from evoplan_gym.predictors.highway import highway_signals
from evoplan_gym.predictors.learned import (
    FitReport,
    LearnedPredictor,
    SignalModel,
    fit_signal_model,
)
from evoplan_gym.predictors.rollouts import (
    Rollout,
    collect_rollouts,
    load_rollouts,
    save_rollouts,
)
from evoplan_gym.predictors.snapshot import SignalExtractor, SnapshotPredictor

__all__ = [
    "FitReport",
    "LearnedPredictor",
    "PredictionErrorReport",
    "Rollout",
    "SignalExtractor",
    "SignalModel",
    "SnapshotPredictor",
    "collect_rollouts",
    "fit_signal_model",
    "highway_signals",
    "load_rollouts",
    "measure_prediction_error",
    "save_rollouts",
]
