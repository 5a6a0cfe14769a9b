"""What a late tracker reports: each sample's cable and the gripper pose it was
captured at, ``delay`` samples after the fact. Shared by the foreign plants."""

from __future__ import annotations

import numpy as np


class DelayedView:
    """The newest ``delay + 1`` samples of a plant's cable and gripper pose, and the one
    a tracker ``delay`` samples late reports (the oldest kept, or the first)."""

    def __init__(self, delay: int):
        if delay < 0:
            raise ValueError("delay >= 0 is required")
        self.delay = delay
        self._history: list[tuple[np.ndarray, np.ndarray]] = []

    def reset(self, points: np.ndarray, pose: np.ndarray) -> None:
        """Forgets every sample: the plant is at rest at ``points`` and ``pose``."""
        self._history = [(points, pose.copy())]

    def record(self, points: np.ndarray, pose: np.ndarray) -> None:
        """Adds the sample just executed, dropping what no late tracker can report."""
        self._history.append((points, pose.copy()))
        del self._history[: -(self.delay + 1)]

    def _reported(self) -> tuple[np.ndarray, np.ndarray]:
        return self._history[max(0, len(self._history) - 1 - self.delay)]

    def points(self) -> np.ndarray:
        """The cable the tracker reports now."""
        return self._reported()[0].copy()

    def pose(self) -> np.ndarray:
        """The gripper pose when that cable was captured."""
        return self._reported()[1].copy()
