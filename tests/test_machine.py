"""What runs and benchmark records say of the machine: its CPU and the library versions decide the arithmetic."""

from __future__ import annotations

import os
import platform

import numpy as np
import torch

from gh_harvest import machine


def test_the_description_names_the_cpu_its_kernels_and_the_versions_that_decide_the_arithmetic():
    info = machine.describe_machine()
    assert info["torch"] == torch.__version__ and info["numpy"] == np.__version__
    assert info["python"] == platform.python_version() and info["cores"] == os.cpu_count()
    assert info["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert info["cpu_features"] is None or set(info["cpu_features"]) <= set(machine.KERNEL_FEATURES)
    assert all(info[package] != "not installed" for package in machine.PACKAGES)
    line = machine.machine_line()
    assert "\n" not in line and info["cpu"] in line and f"torch {torch.__version__}" in line


def test_without_proc_cpuinfo_the_cpu_comes_from_platform_and_no_features_are_claimed(monkeypatch):
    def no_proc(*args, **kwargs):
        raise FileNotFoundError("/proc/cpuinfo")

    monkeypatch.setattr(machine, "open", no_proc, raising=False)  # the module's own open, as on macOS
    assert machine.cpu_model() == (platform.processor() or platform.machine() or "unknown")
    assert machine.kernel_features() is None
    assert "features unknown" in machine.machine_line()


def test_a_cpu_with_none_of_the_features_says_none_not_unknown(monkeypatch):
    monkeypatch.setattr(machine, "_cpuinfo_field", lambda name: "fpu sse sse2" if name == "flags" else "Old CPU")
    assert machine.kernel_features() == []
    assert "features none of avx2/avx512f" in machine.machine_line()


def test_a_missing_package_is_named_not_raised():
    assert machine._version("no-such-package-gh-harvest") == "not installed"
