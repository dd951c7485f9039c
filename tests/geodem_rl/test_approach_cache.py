"""Granular episode starts: each bank bed's approach runs once and later episodes on that bed start
from its cached end state, giving the same episodes, bit for bit, as running every approach."""

import numpy as np
import pytest
import torch

from geodem_rl.config import TaskConfig
from geodem_rl.env import RetrievalEnv

# A shallow bed (1000 beads) keeps the bank cheap, with a threshold its pushes reach; two beds (one per
# side) are reused; episodes end by their 2-step time limit, so every other step starts new episodes.
TASK = TaskConfig(mode="granular", objects=("cube",), num_envs=2, seed=5, beads=1000, beds_per_object=2,
                  max_episode_steps=2, force_threshold_n=1.0)


@pytest.mark.slow  # ~3 minutes: a granular task's compile, bank and a dozen approaches
def test_cached_approaches_give_the_same_episodes():
    cached, live = RetrievalEnv(TASK, progress=False), RetrievalEnv(TASK, cache_approach=False, progress=False)
    assert live._approach_cache is None and cached._approach_cache is not None
    first = cached.get_observations()["policy"].clone()
    acts = torch.tensor([[2.0, 1.0, 1.0, 0.0], [2.0, 0.0, 2.0, 0.0]])
    for _ in range(4):
        (oc, rc, dc, _), (ol, rl, dl, _) = cached.step(acts), live.step(acts)
        assert torch.equal(oc["policy"], ol["policy"]) and torch.equal(rc, rl) and torch.equal(dc, dl)
    assert cached.approach_cache_hits >= 2  # later episodes started from the cache
    forces = oc["policy"].numpy()[:, [3, 4, 5, 9, 10, 11]]  # the newest entry's filtered finger forces
    assert np.abs(forces).max() > 0  # the fingers pushed on something above the threshold
    for a, b in zip(cached.scene.env_states([0, 1]), live.scene.env_states([0, 1])):
        for key in set(a) - {"cl_finger_point", "bf_point"}:  # contact points: read only where a force is
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert cached.total_misses == live.total_misses

    # a later process on the same bank reads the stored approaches instead of running them
    stored = RetrievalEnv(TASK, progress=False)
    assert stored._approach_cache.loaded >= 1
    assert torch.equal(stored.get_observations()["policy"], first)
    for e in range(TASK.num_envs):
        assert stored.scene.bed_index[e] in cached._approach_cache
        want = cached._approach_cache[stored.scene.bed_index[e]]
        got = stored.scene.env_states([e])[0]
        for key in ("x", "v", "w", "shear", "obj_x", "gr_pos", "tac_net"):
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)
