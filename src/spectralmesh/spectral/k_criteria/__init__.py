"""k criteria: how ``prepare --k auto`` chooses the size of the low band (registry in :mod:`.base`).

``energy`` (:mod:`.energy`) and ``knee`` (:mod:`.knee`) read the energy curve of the training
deformations; ``validated`` (:mod:`spectralmesh.workflows.choose_k`) fits a model per k of a sweep
and scores it on the validation split.
"""
from .base import (DEFAULT_CRITERION, DEFAULT_K_MAX, K_CRITERIA, KChoice, KContext, KCriterion, get_k_criterion,
                   option_flag, register_k_criterion)
from . import energy, knee  # noqa: E402,F401  (registration)

# ``validated`` fits models (train, apps, metrics: layers above this one): declared here, imported on first use
K_CRITERIA.declare("validated", "spectralmesh.workflows.choose_k")
from ..energy import knee_index, smallest_k_reaching

__all__ = ["K_CRITERIA", "KChoice", "KContext", "KCriterion", "register_k_criterion", "get_k_criterion",
           "DEFAULT_K_MAX", "DEFAULT_CRITERION", "option_flag", "smallest_k_reaching", "knee_index"]
