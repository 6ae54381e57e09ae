"""Experimental: potential-based shaping from the true map (training only)."""
import numpy as np
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.world import OBSTACLE, FRUIT, BASE

CAP_D = 40

def bfs(world, i, sources):
    """Distances over walkable cells of env i from flat (local padded) source indices."""
    n = world.cells_per_env
    start = world.env_starts[i]
    cells = world.cells[start:start + n]
    free = cells < OBSTACLE
    dist = np.full(n, CAP_D, dtype=np.int32)
    if len(sources) == 0:
        return dist
    dist[sources] = 0
    frontier = np.asarray(sources)
    offs = world.move_offsets[:4]
    d = 0
    while len(frontier):
        d += 1
        nb = (frontier[:, None] + offs[None, :]).ravel()
        nb = nb[(nb >= 0) & (nb < n)]
        nb = nb[free[nb] & (dist[nb] > d)]
        nb = np.unique(nb)
        dist[nb] = d
        frontier = nb
    return dist

class ShapedHarvestVecEnv(HarvestVecEnv):
    def __init__(self, *a, shaping_scale=10.0, gamma=0.99, **k):
        self.shaping_scale, self.gamma = shaping_scale, gamma
        super().__init__(*a, **k)
        self._dbase = None

    def _maps(self, i):
        w = self.world
        start = w.env_starts[i]
        self._dbase[i] = bfs(w, i, [w.base[i]])
        fr = np.flatnonzero(w.cells[start:start + w.cells_per_env] == FRUIT)
        self._dfruit[i] = bfs(w, i, fr)

    def _phi(self, idx=None):
        w = self.world
        idx = np.arange(self.num_envs) if idx is None else idx
        pos = w.position[idx]
        full = w.load[idx] >= w.config.capacity
        d = np.where(full, self._dbase[idx, pos], self._dfruit[idx, pos])
        return -self.shaping_scale * d.astype(np.float32)

    def _new_episode(self, i, *a, **k):
        super()._new_episode(i, *a, **k)
        if self._dbase is None:
            self._dbase = np.zeros((self.num_envs, self.world.cells_per_env), dtype=np.int32)
            self._dfruit = np.zeros_like(self._dbase)
        self._maps(i)

    def step_wait(self):
        phi0 = self._phi()
        reward, terminated, truncated, _, collected = self.world.step(self._actions)
        for i in np.flatnonzero(collected):
            self._maps(i)
        phi1 = np.where(terminated, 0.0, self._phi())
        shaped = reward + self.gamma * phi1 - phi0
        obs = self.world.observe()
        done = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done).tolist():
            infos[i] = self.world.info(i, success=bool(terminated[i]))
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            self._new_episode(i)
            obs[i] = self.world.observe_one(i)
            self.reset_infos[i] = self.world.info(i, success=False)
        return obs, shaped.astype(np.float32), done, infos
