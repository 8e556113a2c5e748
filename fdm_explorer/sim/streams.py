"""Random streams: one generator per episode slot, so an episode's draws are its own.

SPEC §7: episode ``i`` of seed ``s`` is fixed by ``(s, i)`` alone. Every random draw of an
episode (starts, a mixture's model, a weave's phase, a random target's turns) comes from
its row's generator, so the same episode comes out whatever is flown beside it. An
evaluation's episode ``i`` draws from :func:`episode_generator` ``(s, i)``
(``SeedSequence(s, spawn_key=(i, stream))``; a baseline's own draws use
:data:`POLICY_STREAM`); a vector env follows Gymnasium: ``reset(seed=s)`` seeds
sub-environment ``j`` with ``s + j``, each then drawing its later episodes from its own
generator."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding

#: ``stream`` of :func:`episode_generator`: the episode's own draws (starts, target).
ENV_STREAM = 0
#: ``stream`` of :func:`episode_generator`: a baseline policy's draws in that episode.
POLICY_STREAM = 1


def check_seed(seed: Any, what: str = "seed") -> int | None:
    """``seed`` as a non-negative int (or None); one-line ``ValueError`` else."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what} = {seed!r} must be a non-negative integer")
    return int(seed)


def episode_generator(
    seed: int | None, episode: int, stream: int = ENV_STREAM
) -> np.random.Generator:
    """The generator of episode ``episode`` of ``seed`` (fresh entropy when ``seed`` is
    None): ``SeedSequence(seed, spawn_key=(episode, stream))``."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(episode, stream)))


def episode_generators(
    seed: int | None, lo: int, hi: int, stream: int = ENV_STREAM
) -> list[np.random.Generator]:
    """:func:`episode_generator` of episodes ``lo .. hi - 1``."""
    return [episode_generator(seed, i, stream) for i in range(lo, hi)]


def gym_generators(seed: int | Sequence[int], rows: Sequence[int]) -> list[np.random.Generator]:
    """Gymnasium's vector-env seeding: the generators of sub-environments ``rows`` for
    ``reset(seed=seed)``: ``np_random(seed + j)`` for an int, ``np_random(seed[j])`` for a
    list of one seed per sub-environment."""
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [seeding.np_random(int(seed) + int(j))[0] for j in rows]
    return [seeding.np_random(int(seed[j]))[0] for j in rows]  # type: ignore[index]


def check_row_states(states: Any, n: int) -> None:
    """One-line ``ValueError`` unless ``states`` is a list of ``n`` generator states (a
    vector env's checkpoint: one per sub-environment)."""
    if not isinstance(states, list) or len(states) != n:
        got = f"{len(states)} states" if isinstance(states, list) else type(states).__name__
        raise ValueError(
            f"RNG states of another layout ({got}) cannot restore {n} "
            "sub-environments: one state per sub-environment expected"
        )


def row_generators(rng: Any, k: int, what: str = "rng") -> list[np.random.Generator]:
    """The ``k`` row generators a reset is given as ``rng``: a sequence of ``k``
    generators (used as they are), or one generator whose ``k`` spawned children the rows
    get (``Generator.spawn``, deterministic given its state)."""
    if isinstance(rng, np.random.Generator):
        return rng.spawn(k)
    gens = list(rng)
    if len(gens) != k or not all(isinstance(g, np.random.Generator) for g in gens):
        raise ValueError(
            f"{what} must be a numpy Generator or a sequence of {k} of them "
            f"(one per reset episode), got {len(gens)} items"
        )
    return gens
