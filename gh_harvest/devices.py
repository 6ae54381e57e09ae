"""The torch device a run asks for, refused in one line where torch cannot use it here."""

from __future__ import annotations

import torch

from gh_harvest.errors import UserError


def check_device(device: str) -> None:
    """Refuse a device torch cannot use here: ``cpu`` and ``auto`` always pass, ``cuda[:N]`` and ``mps`` need one.

    SB3 would fall back to the CPU for a missing GPU while the run's config.yaml says ``cuda``; a run asks for
    the device it gets (``--device cpu`` reruns a GPU run's config here).
    """
    if device == "auto":
        return
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError):
        raise UserError(f"device must be a torch device such as cpu, cuda or cuda:0, got {device!r}") from None
    if parsed.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0 or (parsed.index or 0) >= count:
            have = f"{count} CUDA device(s)" if count else "no CUDA device (a CPU build of torch, or no GPU)"
            raise UserError(
                f"device {device!r} is not available: torch here sees {have}; use --device cpu, or on a GPU "
                "machine install a CUDA build of torch (see the README)"
            )
    elif parsed.type == "mps" and not torch.backends.mps.is_available():
        raise UserError(f"device {device!r} is not available here (no Apple GPU); use --device cpu")
    elif parsed.type not in ("cpu", "cuda", "mps"):
        raise UserError(f"device must be cpu, cuda, cuda:N or mps, got {device!r}")
