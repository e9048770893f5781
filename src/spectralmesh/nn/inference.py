"""Values a network computes from its own tensors alone, kept between inference calls.

Some layers recompute, at every call, values that depend on nothing but their parameters and
buffers: the masked pair coefficients A_p and the normalised residual weights of the vcConv layers
(paper 4.3), their sparse scatter and weight matrices, the folded kernels of a last decoder block
(:mod:`spectralmesh.nn.vcconv`). A model loaded for inference (:func:`inference_cache`, which
``MeshModel.load`` switches on) computes each once and keeps it, under one rule for every value:

    a value is kept with the state of each tensor it is made from (weights and buffers alike) and
    reused only while that state is unchanged; the state of a tensor is its storage address, its
    version counter, its dtype and its device.

So ``module.to(dtype)`` or ``module.to(device)`` (new tensors: new storage, dtype or device) and
any in-place change of a tensor (an unfused optimiser step, ``load_state_dict``, ``copy_``,
``zero_``: each bumps the version counter) make the next call compute the value again. An entry
holds the tensors it was made from, so their storage stays allocated while it is kept and its
address cannot pass to another tensor. A value made from no tensor at all would never be
recomputed: pass the buffers it is made from.

Never while training: :func:`cached` computes afresh whenever the module is in training mode or
anything records gradients (``no_grad`` / ``inference_mode`` only). The cache is off unless
switched on, because a *fused* optimiser step (PyTorch's fused Adam) writes the weights in place
without bumping their version counter: a model that trains must not keep values between steps.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable

import torch
from torch import nn


def tensor_state(tensors: Iterable[torch.Tensor]) -> tuple:
    """The state the rule compares: (storage address, version counter, dtype, device) per tensor."""
    return tuple((t.data_ptr(), t._version, t.dtype, t.device) for t in tensors)


class Frozen:
    """The values kept for one module, by name (see the module docstring for the rule)."""

    def __init__(self):
        self._values: dict[str, tuple[tuple, tuple[torch.Tensor, ...], Any]] = {}

    def __len__(self) -> int:
        return len(self._values)

    def states(self) -> dict[str, tuple]:
        """Per kept value, the state of its tensors when it was made (tests, inspection)."""
        return {name: v[0] for name, v in self._values.items()}

    def get(self, name: str, tensors: torch.Tensor | Iterable[torch.Tensor], make: Callable[[], Any]) -> Any:
        """The kept value ``name`` if ``tensors`` are in the state it was made from, else ``make()``
        (kept in its place)."""
        tensors = (tensors,) if isinstance(tensors, torch.Tensor) else tuple(tensors)
        state = tensor_state(tensors)
        hit = self._values.get(name)
        if hit is None or hit[0] != state:
            hit = (state, tensors, make())
            self._values[name] = hit
        return hit[2]


def cached(module: nn.Module, name: str, tensors: torch.Tensor | Iterable[torch.Tensor],
           make: Callable[[], Any]) -> Any:
    """``make()``, a function of ``tensors`` (those of ``module``, a tensor or a sequence) alone:
    kept in ``module``'s :class:`Frozen` when its cache is on (:func:`inference_cache`), the module
    is in eval mode and nothing records gradients; computed afresh otherwise."""
    frozen = module._frozen
    if frozen is None or module.training or torch.is_grad_enabled():
        return make()
    return frozen.get(name, tensors, make)


def cache_is_on(module: nn.Module) -> bool:
    """Whether ``module`` keeps values (:func:`inference_cache`)."""
    return module._frozen is not None


def inference_cache(module: nn.Module, on: bool = True) -> int:
    """Switch the cache of every module under ``module`` that keeps values (those with a
    ``_frozen`` slot, None when off) on (empty) or off. Only for a model that will not be trained
    in this process (``MeshModel.load``). Returns the number of modules switched."""
    n = 0
    for m in module.modules():
        if "_frozen" in m.__dict__:
            m._frozen = Frozen() if on else None
            n += 1
    return n
