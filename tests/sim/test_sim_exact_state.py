"""``exact_state``: another env of the same task, given it, steps bit for bit as the first.

Real robosuite envs (Reaching-Sim, Placing-Sim). A snapshot alone restores the picture but
not the motion (MuJoCo's warm start and robosuite's controllers are not in it): with the
exact state too, 30 more random steps give the same observations in both envs.
"""

from __future__ import annotations

import numpy as np
import pytest

from learners.evaluative.tasks import make_env


def _copy(task: str, exact: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
    first, second = make_env(task, seed=1), make_env(task, seed=1)
    first.reset(seed=1)
    second.reset(seed=2)
    rng = np.random.default_rng(0)
    shape = first.action_space.shape
    for _ in range(7):
        first.step(rng.uniform(-1, 1, shape).astype(np.float32))
    base = first.unwrapped
    snapshot, state = base.snapshot(), base.exact_state()
    second.unwrapped.restore(snapshot)
    if exact:
        second.unwrapped.load_exact_state(state)
    a, b = [], []
    for _ in range(30):
        action = rng.uniform(-1, 1, shape).astype(np.float32)
        a.append(first.step(action)[0])
        b.append(second.step(action)[0])
    return a, b


@pytest.mark.parametrize("task", ["reaching-sim", "placing-sim"])
def test_exact_state_makes_another_env_step_the_same(task: str) -> None:
    a, b = _copy(task, exact=True)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_a_snapshot_alone_drifts() -> None:
    a, b = _copy("reaching-sim", exact=False)
    assert not all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert np.allclose(a[-1], b[-1], atol=1e-3)  # the same motion, not the same bits
