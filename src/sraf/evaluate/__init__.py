"""Evaluation of a plan: the paper's sampled exposure, Monte Carlo survival, and the IR-SIM replay."""

from .exposure import ExactExposure, SampledExposure, exact_exposure, sampled_exposure
from .montecarlo import SurvivalEstimate, montecarlo_survival

__all__ = ["sampled_exposure", "exact_exposure", "SampledExposure", "ExactExposure", "montecarlo_survival",
           "SurvivalEstimate"]
