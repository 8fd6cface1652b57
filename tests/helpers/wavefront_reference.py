"""The numpy geodesic wavefront CrowdNav used before it was compiled: the reference that
`navgrid._wavefront` / `navgrid._extend` must match bit for bit (distances and parents)."""

from __future__ import annotations

import numpy as np

from evoplan_gym.envs.crowdnav.navgrid import _offsets


def _wavefront(pad_free: np.ndarray, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact 8-connected Dijkstra from flat index ``goal`` over ``pad_free``, settling a whole
    one-cell-wide distance bucket per iteration. Returns flat (distance in cells, parent)."""
    blocked = ~pad_free.ravel()
    offsets, lengths = _offsets(pad_free.shape[1])
    # Blocked cells hold -inf while the wave runs, so "candidate < dist" alone rejects them.
    dist = np.where(blocked, -np.inf, np.inf)
    parent = np.full(dist.size, -1, dtype=np.intp)
    dist[goal], parent[goal] = 0.0, goal
    queued = np.zeros(dist.size, dtype=bool)  # keeps every cell at most once in the frontier
    frontier = np.array([goal], dtype=np.intp)
    while frontier.size:
        d = dist[frontier]
        settle = d < d.min() + 1.0
        current = frontier[settle]
        neighbours = (current[:, None] + offsets).ravel()
        candidate = (d[settle][:, None] + lengths).ravel()
        better = np.flatnonzero(candidate < dist[neighbours])
        neighbours, candidate = neighbours[better], candidate[better]
        np.minimum.at(dist, neighbours, candidate)
        won = dist[neighbours] == candidate
        parent[neighbours[won]] = current[better[won] // len(offsets)]
        queued[current] = False
        fresh = np.unique(neighbours[won])
        fresh = fresh[~queued[fresh]]
        queued[fresh] = True
        frontier = np.concatenate((frontier[~settle], fresh))
    dist[blocked] = np.inf
    return dist, parent


def _extend(dist: np.ndarray, parent: np.ndarray, band: np.ndarray, steps: int, row: int) -> None:
    """Give the ``band`` cells within ``steps`` steps of reached cells a distance and parent
    (in place): nearest reached neighbour plus the step, relaxed ``steps`` times."""
    offsets, lengths = _offsets(row)
    targets = np.flatnonzero(band.ravel())
    for _ in range(steps):
        sources = targets[:, None] - offsets  # the neighbour each step arrives from
        candidate = dist[sources] + lengths
        best = candidate.argmin(axis=1)
        value = candidate[np.arange(targets.size), best]
        improve = value < dist[targets]
        dist[targets[improve]] = value[improve]
        parent[targets[improve]] = sources[improve, best[improve]]
