"""The downstream reward wrapper pays theta^T phi(s, a), the arrival included (Eq. 2 per step)."""

import numpy as np

from learners.preference import TRUE_THETA, feature_spec
from learners.preference.downstream import LinearFeatureReward
from learners.preference.pool import make_env


def test_linear_feature_reward_matches_pooled_phi():
    task = "reaching-sim"
    theta = TRUE_THETA[task]
    env = LinearFeatureReward(make_env(task), theta, task)
    env.reset(seed=0)
    start = env.unwrapped.place([0.0, -0.14])  # just in front of the blue line
    env._obs = np.asarray(start, dtype=float)
    spec, names = feature_spec(task), env.unwrapped.scene_graph_names
    a = np.array([0.0, 1.0])  # 2.5 cm toward +y: into the target area
    phi0 = spec.phi(env.unwrapped.scene_graph(start, a)[None], start[None], a[None], names)[0]
    obs, r, term, trunc, info = env.step(a)
    assert term and info["is_success"] and info["env_reward"] == 1.0
    zero = np.zeros(2)
    phi1 = spec.phi(env.unwrapped.scene_graph(obs, zero)[None], obs[None], zero[None], names)[0]
    assert phi1[spec.names.index("inside(gripper, targetArea)")] == 1.0
    assert r == np.float64(theta @ (phi0 + phi1))
    assert r > 0 > theta @ phi0  # the arrival pays for the step into it, which costs
    env.close()
