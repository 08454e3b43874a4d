"""Small constant tensors made from Python numbers, once per device, for the eager step.

On CUDA, ``torch.tensor(values, device="cuda")`` copies from pageable host memory, which
synchronises the host with the stream: called inside the step, it stalls every substep.
Compiled, inductor folds such a tensor into the graph; eager, `constant` makes it once per
(values, device, dtype) and hands back the same tensor afterwards. Callers must not write
into what it returns.
"""

from __future__ import annotations

import torch
from torch import Tensor

_MADE: dict[tuple, Tensor] = {}


def constant(values: tuple, device: torch.device | str, dtype: torch.dtype | None = None) -> Tensor:
    """``torch.tensor(values, dtype=dtype, device=device)``, made once per device (see above).

    Args:
        values: numbers or nested tuples of numbers (hashable, so they key the cache).
    """
    if torch.compiler.is_compiling():  # traced: folded into the graph, nothing to cache
        return torch.tensor(values, dtype=dtype, device=device)
    key = (values, torch.device(device), dtype)
    made = _MADE.get(key)
    if made is None:
        made = _MADE[key] = torch.tensor(values, dtype=dtype, device=device)
    return made
