"""``dualguide oracle-check``: how often a synthetic human's labels are right where learners go.

A synthetic human is a measuring instrument: its labels are only as good as its critic's
ranking of actions on the states a learner reaches, which are not the states the oracle was
trained on. This check measures that ranking against a Monte-Carlo ground truth:

1. An EF-100 % learner trains against the oracle for ``steps`` steps (the task's 10k preset,
   on the given task rules and the authors' reward scale), and every labelled step in the
   early and late windows is kept: (s, a), the oracle's label, a* (the action the oracle's
   rule compared with: the deterministic one, or the authors' sampled one, drawn exactly as
   the oracle drew it) and the snapshot of the moment before a.
2. For a sample of those steps, the ground truth: from the snapshot, take a (then a*), and
   roll out the oracle's own deterministic policy until the episode terminates (or
   ``rollout_cap`` steps), the discounted task reward being the Monte-Carlo Q(s, a)
   (Q(s, a*)). The true label is the oracle's rule applied to those two returns.
3. Per window: accuracy (oracle label = true label), P(+1 | truth -1) (approving what the
   truth rejects), P(+1) under both, and how many rollouts hit the cap.

The oracle is accepted at accuracy >= ``ACCEPT_ACCURACY`` in both windows. For Reaching-Sim
the oracle's own policy is also timed against the optimum (``sim.reaching.steps_to_go``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from learners.evaluative.teachers import alpha_schedule
from learners.profiles import profile
from learners.teacher import BAD, GOOD, EvaluativeQuery
from sim import catalog
from sim.catalog import REACHING_SIM

ACCEPT_ACCURACY = 0.9
WINDOWS: tuple[tuple[int, int], ...] = ((1, 1_000), (3_001, 4_000))

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class LabelledStep:
    """One labelled step of the learner: what the oracle saw and said.

    step: the learner's env step T (Eq. 1's alpha depends on it).
    state, action: (s, a) of the query.
    label: the oracle's answer (+1 / -1).
    a_star: the action the oracle's rule compared a with, in env space.
    snapshot: the env's snapshot of the moment before a was taken.
    """

    step: int
    state: np.ndarray
    action: np.ndarray
    label: int
    a_star: np.ndarray
    snapshot: Any


def rule_label(q_a: float, q_star: float, step: int, rule: str) -> int:
    """Eq. 1 on two Q values, in the oracle's form (``teachers.EFOracle``)."""
    alpha = alpha_schedule(step)
    if rule == "authors":
        return BAD if q_a < alpha * q_star else GOOD
    return GOOD if q_a >= q_star - (1.0 - alpha) * abs(q_star) else BAD


def mc_return(
    env: Any, snapshot: Any, action: np.ndarray, policy: Policy, gamma: float, cap: int
) -> tuple[float, bool]:
    """Discounted task reward of taking ``action`` at ``snapshot`` and then following
    ``policy`` until a termination; (return, whether the rollout was cut at ``cap``).

    The env's own horizon is ignored (the rollout goes on past ``truncated``): Q of an
    infinite-horizon discounted task, as SAC bootstraps it."""
    env.restore(snapshot)
    obs, reward, terminated, _, _ = env.step(np.asarray(action, dtype=np.float64))
    total, discount = float(reward), gamma
    for _ in range(cap):
        if terminated:
            return total, False
        obs, reward, terminated, _, _ = env.step(policy(obs))
        total += discount * float(reward)
        discount *= gamma
    return total, not terminated


def score(
    records: list[LabelledStep],
    env: Any,
    policy: Policy,
    rule: str,
    gamma: float = 0.99,
    cap: int = 200,
    progress: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Accuracy of ``records``' labels against the Monte-Carlo truth (module doc, step 2)."""
    truth, said, capped, gaps = [], [], 0, []
    for r in records:
        q_a, cut_a = mc_return(env, r.snapshot, r.action, policy, gamma, cap)
        q_star, cut_star = mc_return(env, r.snapshot, r.a_star, policy, gamma, cap)
        capped += int(cut_a) + int(cut_star)
        truth.append(rule_label(q_a, q_star, r.step, rule))
        gaps.append(abs(q_a - q_star) / max(abs(q_star), 1e-9))
        said.append(int(r.label))
        if progress is not None:
            progress()
    t, s = np.asarray(truth), np.asarray(said)
    n = len(t)
    wrong_approved = s[t == BAD] == GOOD
    return {
        "n": n,
        "accuracy": float(np.mean(t == s)) if n else None,
        "p_good_given_truth_bad": float(np.mean(wrong_approved)) if wrong_approved.size else None,
        "truth_bad": int(np.sum(t == BAD)),
        "p_good_oracle": float(np.mean(s == GOOD)) if n else None,
        "p_good_truth": float(np.mean(t == GOOD)) if n else None,
        "rollouts_capped": capped,
        # how far apart the two true returns are, relative to |Q(s, a*)|: Eq. 1's margin is
        # 1 - alpha ~ 0.1 %, so labels with gaps near it are hard for any critic
        "median_relative_gap": float(np.median(gaps)) if gaps else None,
        "share_gap_below_1pct": float(np.mean(np.asarray(gaps) < 0.01)) if gaps else None,
    }


class RecordingTeacher:
    """Passes queries to the oracle and keeps the labelled steps inside the windows."""

    wants_snapshots = True

    def __init__(self, oracle: Any, windows: tuple[tuple[int, int], ...]) -> None:
        self.oracle = oracle
        self.windows = windows
        self.records: dict[int, list[LabelledStep]] = {i: [] for i in range(len(windows))}

    def a_star(self, state: np.ndarray, step: int) -> np.ndarray:
        """The action the oracle's rule compares with at this step (env space)."""
        if self.oracle.rule == "authors":
            scaled = self.oracle.sampled_action(state, step).numpy()[0]
            return self.oracle.model.policy.unscale_action(scaled).astype(np.float64)
        return self.oracle.best_action(state).astype(np.float64)

    def evaluate(self, query: EvaluativeQuery) -> int:
        label = self.oracle.evaluate(query)
        for i, (lo, hi) in enumerate(self.windows):
            if lo <= query.step <= hi and len(query.recent_snapshots) >= 2 and label != 0:
                self.records[i].append(
                    LabelledStep(
                        step=query.step,
                        state=np.array(query.state),
                        action=np.array(query.action),
                        label=int(label),
                        a_star=self.a_star(query.state, query.step),
                        snapshot=query.recent_snapshots[-2],
                    )
                )
        return label

    def compare(self, a: Any, b: Any) -> int:
        return self.oracle.compare(a, b)


@dataclass(frozen=True)
class CheckSettings:
    """What ``oracle_check`` runs: see the module doc.

    steps: the EF-100 % learner's budget (the last window's end).
    sample: labelled steps scored per window (drawn at random from the window's).
    rollout_cap: most policy steps of one Monte-Carlo rollout (None: the task's own, its
        profile's ``oracle_rollout_cap``).
    reaching_episodes: Reaching-Sim episodes timing the oracle against the optimum.
    """

    windows: tuple[tuple[int, int], ...] = WINDOWS
    steps: int = 4_000
    sample: int = 150
    rollout_cap: int | None = None
    reaching_episodes: int = 20
    seed: int = 0
    oracle_rule: str = "authors"
    task_rules: str = "authors"


def learner_config(task: str, rules: str) -> Any:
    """The EF-100 % learner's config: the task's 10k preset on the rules, authors' scale
    (a task with only its own rules, Lunar-Lander, keeps its preset)."""
    from learners.evaluative.config import resolve_preset

    config = resolve_preset(task, f"{task}-10k")
    if len(catalog.task(task).rules) == 1:
        return config
    return config.replace(task_rules=rules, reward_scale=profile(task).authors_reward_scale)


def reaching_steps(oracle: Any, episodes: int, rules: str, cap: int = 200) -> dict[str, Any]:
    """The oracle's deterministic policy on Reaching-Sim against the optimum (steps_to_go)."""
    from learners.evaluative.tasks import make_env
    from sim.reaching import steps_to_go

    env = make_env(REACHING_SIM.name, rules=rules)
    taken, optimal, failures = [], [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=300_000 + i)
        best, n, info = steps_to_go(obs, env.unwrapped.layout, env.unwrapped.step_size), 0, {}
        while n < cap:
            obs, _, terminated, _, info = env.step(oracle.best_action(obs))
            n += 1
            if terminated:
                break
        if info.get("is_success"):
            taken.append(n)
            optimal.append(best)
        else:
            failures += 1
    env.close()
    return {
        "episodes": episodes,
        "successes": episodes - failures,
        "mean_steps": float(np.mean(taken)) if taken else None,
        "mean_optimal_steps": float(np.mean(optimal)) if optimal else None,
        "extra_steps_per_episode": float(np.mean(np.subtract(taken, optimal))) if taken else None,
    }


def oracle_check(
    task: str, settings: CheckSettings = CheckSettings(), oracle_file: Path | None = None
) -> dict[str, Any]:
    """Run the check (module doc) and return its figures (``accepted`` among them)."""
    from tqdm import tqdm

    from learners.evaluative.learner import build_learner
    from learners.evaluative.tasks import make_env
    from learners.evaluative.teachers import EFOracle, oracle_path

    if settings.rollout_cap is None:
        settings = replace(settings, rollout_cap=profile(task).oracle_rollout_cap)
    rules = catalog.task(task).rules_for(settings.task_rules)
    path = oracle_file or oracle_path(task, rules)
    oracle = EFOracle.load(path, rule=settings.oracle_rule, seed=settings.seed)
    recorder = RecordingTeacher(oracle, settings.windows)
    config = learner_config(task, rules)
    learner = build_learner(task, "ef-100", recorder, config, seed=settings.seed)
    bar = tqdm(total=settings.steps, desc=f"{task}: EF-100 % learner", unit="step")

    def on_step(record: dict[str, Any]) -> None:
        bar.update(1)

    learner.learn(settings.steps, progress=on_step)
    bar.close()

    env = make_env(task, rules=rules)
    rng = np.random.default_rng(settings.seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        return oracle.best_action(obs)

    windows = []
    for i, (lo, hi) in enumerate(settings.windows):
        pool = recorder.records[i]
        pick = rng.choice(len(pool), size=min(settings.sample, len(pool)), replace=False)
        chosen = [pool[j] for j in sorted(pick)]
        wbar = tqdm(total=len(chosen), desc=f"{task}: truth, steps {lo}-{hi}", unit="label")
        result = score(
            chosen,
            env,
            policy,
            settings.oracle_rule,
            config.gamma,
            settings.rollout_cap,
            progress=wbar.update,
        )
        wbar.close()
        windows.append({"from_step": lo, "to_step": hi, "labelled": len(pool), **result})
    env.close()
    figures: dict[str, Any] = {
        "task": task,
        "oracle": str(Path(path).name),
        "settings": asdict(settings),
        "windows": windows,
        "accepted": all(
            w["accuracy"] is not None and w["accuracy"] >= ACCEPT_ACCURACY for w in windows
        ),
        "learner_successes": int(learner.stats().get("train_successes", 0)),
    }
    if profile(task).exact_teacher:  # its optimum is known: time the oracle against it
        figures["own_policy"] = reaching_steps(oracle, settings.reaching_episodes, rules)
    return figures


def write_manifest(oracle_file: Path, figures: dict[str, Any]) -> Path:
    """Store the figures under ``oracle_check`` in the oracle's JSON manifest."""
    manifest = oracle_file.with_suffix(".json")
    data = json.loads(manifest.read_text()) if manifest.exists() else {}
    data["oracle_check"] = figures
    manifest.write_text(json.dumps(data, indent=2) + "\n")
    return manifest


def format_figures(figures: dict[str, Any]) -> str:
    """The check as a few lines a person reads."""
    lines = [f"{figures['task']} oracle {figures['oracle']}:"]
    for w in figures["windows"]:
        acc = "n/a" if w["accuracy"] is None else f"{w['accuracy']:.3f}"
        bad = w["p_good_given_truth_bad"]
        lines.append(
            f"  steps {w['from_step']}-{w['to_step']}: accuracy {acc} on {w['n']} labels "
            f"(of {w['labelled']}); P(+1 | truth -1) = "
            f"{'n/a' if bad is None else f'{bad:.3f}'} over {w['truth_bad']}; "
            f"P(+1) oracle {w['p_good_oracle']:.3f} / truth {w['p_good_truth']:.3f}; "
            f"rollouts capped {w['rollouts_capped']}"
            + (
                f"; median |Q(a) - Q(a*)| / |Q(a*)| {w['median_relative_gap']:.4f}, "
                f"{100 * w['share_gap_below_1pct']:.0f} % below 1 %"
                if w["median_relative_gap"] is not None
                else ""
            )
        )
    own = figures.get("own_policy")
    if own:
        lines.append(
            f"  own policy: {own['successes']}/{own['episodes']} episodes reach the target, "
            f"mean {own['mean_steps']} steps against the optimum's {own['mean_optimal_steps']}"
        )
    verdict = "accepted" if figures["accepted"] else "NOT accepted"
    lines.append(f"  {verdict} (accuracy >= {ACCEPT_ACCURACY} in every window)")
    return "\n".join(lines)


def markdown_table(checks: list[dict[str, Any]]) -> str:
    """oracle-check figures of several oracles as one Markdown table (RESULTS.md)."""
    lines = [
        "| oracle | window (learner steps) | labels scored | accuracy | P(+1 \\| truth −1) "
        "| P(+1): oracle / truth | median relative gap | own policy | accepted |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for figures in checks:
        own = figures.get("own_policy")
        own_text = (
            f"{own['successes']}/{own['episodes']} reach, {own['mean_steps']:.2f} steps "
            f"(optimum {own['mean_optimal_steps']:.2f})"
            if own and own["mean_steps"] is not None
            else ""
        )
        for w in figures["windows"]:
            bad = w["p_good_given_truth_bad"]
            gap = w.get("median_relative_gap")
            lines.append(
                f"| {figures['task']}: {figures['oracle']} | {w['from_step']:,}–{w['to_step']:,} "
                f"| {w['n']} of {w['labelled']} | {w['accuracy']:.3f} "
                f"| {'n/a' if bad is None else f'{bad:.3f}'} ({w['truth_bad']} truth −1) "
                f"| {w['p_good_oracle']:.2f} / {w['p_good_truth']:.2f} "
                f"| {'' if gap is None else f'{gap:.4f}'} | {own_text} "
                f"| {'yes' if figures['accepted'] else 'no'} |"
            )
    return "\n".join(lines)
