"""What the export and deploy tests share: the check that two controllers act alike up to float rounding."""

from __future__ import annotations

from gh_harvest.equivalence import Comparison

# |Q_torch - Q_onnx| over |Q|: float rounding is about 1e-6 here (the shipped models: 1e-6 to 5e-6).
RELATIVE_Q_TOLERANCE = 1e-4


def assert_acts_alike(comparison: Comparison) -> None:
    """Q-values within float rounding on every step played from the same history; episodes that parted did so
    at near-ties (the reference's top two values within the tolerance)."""
    tolerance = RELATIVE_Q_TOLERANCE * max(1.0, comparison.max_abs_q)
    assert comparison.max_q_difference <= tolerance, comparison.max_q_difference
    assert all(row.get("q_gap", float("inf")) <= tolerance for row in comparison.parted), comparison.parted
    assert len(comparison.parted) <= comparison.episodes // 100, comparison.parted  # rare: 1 % at most
