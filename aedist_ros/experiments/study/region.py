"""Arm A's meta-training region and the distance of a goal from it (used by the jobs and the
analysis alike, so neither imports the other)."""
from __future__ import annotations

import numpy as np

#: per-coordinate bounds of the meta-training square (point_goal's default goal distribution)
REGION = (-0.5, 0.5)


def region_distance(goal) -> float:
    """Euclidean distance of ``goal`` from the meta-training square (0 inside it)."""
    g = np.asarray(goal, dtype=np.float64)
    return float(np.linalg.norm(g - np.clip(g, *REGION)))
