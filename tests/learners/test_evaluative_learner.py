"""SAC with a human critic: where feedback lands, how often EF asks, the actor's gradient
through H, and save -> load -> continue. Real Lunar-Lander env, tiny networks and budgets."""

import numpy as np
import pytest
import torch as th

from learners.evaluative import PRESETS, build_learner, load_learner
from learners.teacher import BAD, GOOD

TINY = PRESETS["lunar-lander"].replace(
    net_arch=(32, 32), batch_size=32, gradient_steps=1, buffer_size=5_000, learning_starts=100
)


class RecordingTeacher:
    """A scripted teacher: +1 when the main engine is off, -1 otherwise; logs every query."""

    wants_snapshots = False

    def __init__(self) -> None:
        self.steps: list[int] = []
        self.actions: list[np.ndarray] = []

    def evaluate(self, query):
        self.steps.append(query.step)
        self.actions.append(np.array(query.action))
        return GOOD if query.action[0] <= 0 else BAD

    def compare(self, a, b):
        return 0


def test_feedback_lands_in_the_buffer_on_the_queried_step_only():
    teacher = RecordingTeacher()
    learner = build_learner("lunar-lander", "ef-50", teacher, TINY, seed=2)
    records = []
    learner.learn(300, progress=records.append)
    buffer = learner.model.replay_buffer
    labels = buffer.feedback[: buffer.pos, 0]
    queried_rows = np.flatnonzero(labels != 0)
    # Step k (1-based) is stored in row k - 1.
    assert (queried_rows + 1).tolist() == teacher.steps
    for row, action in zip(queried_rows, teacher.actions, strict=True):
        np.testing.assert_allclose(buffer.actions[row, 0], action, atol=1e-6)
        assert labels[row] == (GOOD if action[0] <= 0 else BAD)
    assert [r["step"] for r in records] == list(range(1, 301))
    assert [r["queried"] for r in records] == [bool(x) for x in labels != 0]
    stats = learner.stats()
    assert stats["queries"] == len(teacher.steps) == records[-1]["queries"]
    assert stats["feedback_fraction"] == pytest.approx(len(teacher.steps) / 300)


@pytest.mark.parametrize(
    ("algo", "low", "high"),
    [
        ("ef-100", 1.0, 1.0),
        ("ef-50", 0.43, 0.57),
        ("ef-25", 0.19, 0.31),
        ("sac", 0.0, 0.0),
    ],
)
def test_ef_asks_on_about_p_of_steps(algo, low, high):
    no_training = TINY.replace(learning_starts=10_000)
    learner = build_learner("lunar-lander", algo, RecordingTeacher(), no_training, seed=1)
    learner.learn(600)
    assert low <= learner.stats()["feedback_fraction"] <= high


def test_actor_gradient_flows_through_the_human_critic():
    """With Q made constant and no entropy term, only H can move the actor, and it does."""
    config = TINY.replace(ent_coef=0.0, learning_rate=3e-3)
    learner = build_learner("lunar-lander", "ef-100", RecordingTeacher(), config, seed=0)
    learner.learn(300)  # H learns the teacher's rule: main engine off is good
    model = learner.model
    with th.no_grad():
        model.critic.weights[-1][:2].zero_()  # Q's twin (heads 0, 1): Q(s, a) = 0 everywhere
        model.critic.biases[-1][:2].zero_()
        model.actor.mu.weight.zero_()  # start the actor at a = 0, H's slope is steep there
        model.actor.mu.bias.zero_()
    model.critic.optimizer.step = lambda *a, **k: None  # keep Q and H as they are
    model.actor.optimizer.state.clear()  # no Adam momentum left from earlier steps
    obs = th.as_tensor(model.replay_buffer.observations[:300, 0])

    def policy_and_h() -> tuple[np.ndarray, float]:
        with th.no_grad():
            actions = model.actor(obs, deterministic=True)
            h = model.q_and_h(obs, actions)[1].min(dim=0).values.mean()
        return actions.numpy(), float(h)

    actor_before = [p.detach().clone() for p in model.actor.parameters()]
    model.lambda_h = 0.0  # without the human term the actor's loss is constant
    model.train(gradient_steps=20, batch_size=64)
    for p, q in zip(model.actor.parameters(), actor_before, strict=True):
        assert th.equal(p, q)
    actions_before, h_before = policy_and_h()
    model.lambda_h = 9.0
    model.train(gradient_steps=60, batch_size=64)
    actions_after, h_after = policy_and_h()
    assert h_after > h_before + 0.2
    assert actions_after[:, 0].mean() < actions_before[:, 0].mean() - 0.2  # engine off


def test_save_load_continue_takes_the_same_next_actions(tmp_path):
    path = tmp_path / "ckpt.pt"
    teacher = RecordingTeacher()
    original = build_learner("lunar-lander", "dref", teacher, TINY, seed=4)

    def save_midway(record):
        if record["step"] == 180:
            original.save(path)  # from inside a step, past learning_starts

    original.learn(180, progress=save_midway)
    original.learn(200)
    resumed = load_learner(path, RecordingTeacher())
    assert resumed.num_timesteps == 180
    assert (
        resumed.stats()["queries"]
        == teacher.steps.index(max(s for s in teacher.steps if s <= 180)) + 1
    )
    resumed.learn(200)
    rows = slice(180, 200)
    a = original.model.replay_buffer.actions[rows, 0]
    b = resumed.model.replay_buffer.actions[rows, 0]
    np.testing.assert_array_equal(a[0], b[0])  # the very next action: bit-identical
    np.testing.assert_allclose(a, b, atol=1e-4)
    obs = original.model.replay_buffer.observations[190, 0]
    np.testing.assert_allclose(original.predict(obs), resumed.predict(obs), atol=1e-5)
    assert resumed.stats()["steps"] == 200


def test_unknown_names_are_rejected_with_the_choices():
    from learners.evaluative import ConfigError

    # ef-<p> takes any 0 < p <= 100 (ef-10 is EF-10 %); a name that is no rate is refused.
    with pytest.raises(ConfigError, match="dref"):
        build_learner("lunar-lander", "ef-ten", None, TINY)
    with pytest.raises(ConfigError, match="reaching-sim"):
        build_learner("lunar", "sac", None, TINY)
    with pytest.raises(ConfigError, match="learning_rate"):
        TINY.replace(learnig_rate=1.0)
