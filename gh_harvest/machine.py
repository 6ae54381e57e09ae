"""The machine a run's numbers come from: what decides its arithmetic besides the seed and the config.

"Same seed, same result" holds on the same machine only: torch picks its CPU kernels by the instruction set
(AVX2, AVX-512, ...) and each sums floats in its own order, so a training on another CPU, or with other
library versions, drifts away after a few updates. Runs and benchmark records say what they ran on.
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

import torch

# The packages whose versions change what a training computes.
PACKAGES = ("torch", "numpy", "gymnasium", "stable-baselines3", "sb3-contrib")
# CPU features that torch's oneDNN kernels (the LSTM, the linear layers) choose their code by.
KERNEL_FEATURES = ("avx2", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile")


def _cpuinfo_field(name: str) -> str | None:
    """The first ``name : value`` of ``/proc/cpuinfo`` (Linux); None where there is none."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                key, _, value = line.partition(":")
                if key.strip() == name:
                    return value.strip()
    except OSError:
        pass
    return None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), or what ``platform`` knows elsewhere."""
    return _cpuinfo_field("model name") or platform.processor() or platform.machine() or "unknown"


def kernel_features() -> list[str] | None:
    """Which of ``KERNEL_FEATURES`` the CPU has; None where ``/proc/cpuinfo`` does not say (not Linux, or no x86
    flags line)."""
    flags = _cpuinfo_field("flags")
    if flags is None:
        return None
    return [feature for feature in KERNEL_FEATURES if feature in flags.split()]


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def describe_machine() -> dict[str, object]:
    """CPU, the instruction set torch's kernels use and the features oneDNN's choose by, cores, and the versions
    of Python and ``PACKAGES``."""
    return {
        "cpu": cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_features": kernel_features(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        **{package: _version(package) for package in PACKAGES},
    }


def machine_line(info: dict[str, object] | None = None) -> str:
    """``describe_machine()`` (or the description ``info`` already made) as one line, for the head of a text
    record."""
    info = describe_machine() if info is None else info
    versions = ", ".join(f"{package} {info[package]}" for package in PACKAGES)
    return (
        f"{info['cpu']} ({info['cores']} cores, torch kernels {info['torch_cpu_capability']}, "
        f"features {_features_text(info['cpu_features'])}); "
        f"Python {info['python']}, {versions}"
    )


def _features_text(features: object) -> str:
    if not isinstance(features, list):
        return "unknown"
    return " ".join(features) or "none of " + "/".join(KERNEL_FEATURES)
