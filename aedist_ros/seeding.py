"""Seeding in one place.

Every random stream in the project comes from here: environments own a
``numpy.random.Generator`` made by :func:`make_rng`, trainers call
:func:`seed_everything` once at start-up.
"""
from __future__ import annotations

import random
from typing import Optional

import numpy as np


def make_rng(seed: Optional[int] = None) -> np.random.Generator:
    """Return a fresh numpy Generator (PCG64) for ``seed`` (None draws OS entropy)."""
    if seed is not None and (not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    return np.random.default_rng(seed)


def spawn_seeds(seed: Optional[int], n: int) -> list[int]:
    """Derive ``n`` independent integer seeds from one seed (numpy SeedSequence)."""
    ss = np.random.SeedSequence(seed)
    return [int(c.generate_state(1)[0]) for c in ss.spawn(n)]


def seed_everything(seed: int, *, deterministic_torch: bool = True) -> None:
    """Seed python's ``random``, numpy's legacy global RNG and torch (if installed)."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a hard dependency in practice
        return
    torch.manual_seed(seed)
    if deterministic_torch:
        torch.use_deterministic_algorithms(True, warn_only=True)
