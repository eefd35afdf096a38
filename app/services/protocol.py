"""The study protocol of appendix 4: tasks, default conditions and budgets, instructions, survey.

Budgets: evaluative trials default to the human-study training steps of Table 4
(1,250 Reaching, 2,500 Placing); preference trials to Table 5's query counts
(60 Reaching-Sim / Lunar-Lander, 70 Placing-Sim). Lunar-Lander was not part of the human
studies; its evaluative default reuses Reaching's 1,250 steps (a choice, not the paper's).
"""

from __future__ import annotations

from dataclasses import dataclass

TASKS: dict[str, str] = {
    "reaching-sim": "Reaching-Sim",
    "placing-sim": "Placing-Sim",
    "lunar-lander": "Lunar-Lander",
}

#: The appendix's task descriptions shown in the instructions.
TASK_DESCRIPTIONS: dict[str, str] = {
    "reaching-sim": "Reaching: The goal is to teach the robot to move its hand to the "
    "designated region on this table.",
    "placing-sim": "Placing: The goal is to teach the robot to put the basketball inside the hoop.",
    "lunar-lander": "Lunar-Lander: The goal is to teach the lander to land softly between "
    "the two flags.",
}

GUIDANCE_TYPES = ("evaluative", "preference")


@dataclass(frozen=True)
class ConditionPreset:
    """A default condition: the label participants' data is filed under and the learner algo."""

    label: str
    algo: str


#: Appendix 4.1 / 4.3 conditions, in the order the counterbalancing indexes refer to.
DEFAULT_CONDITIONS: dict[str, tuple[ConditionPreset, ...]] = {
    "evaluative": (
        ConditionPreset("EF-50%", "ef-50"),
        ConditionPreset("EF-25%", "ef-25"),
        ConditionPreset("DREF", "dref"),
    ),
    "preference": (
        ConditionPreset("DRPL", "drpl"),
        ConditionPreset("random_fragment", "random_fragment"),
        ConditionPreset("DRPL-SS", "drpl-ss"),
    ),
}

#: Algorithms a condition may use, per guidance type.
ALGOS: dict[str, tuple[str, ...]] = {
    "evaluative": ("ef-100", "ef-50", "ef-25", "dref", "sac"),
    "preference": ("drpl", "random_fragment", "full_trajectory", "drpl-ss"),
}

_EVALUATIVE_STEPS = {"reaching-sim": 1250, "placing-sim": 2500, "lunar-lander": 1250}
_PREFERENCE_QUERIES = {"reaching-sim": 60, "placing-sim": 70, "lunar-lander": 60}


def default_budget(task: str, guidance: str) -> int:
    """Training steps (evaluative) or queries (preference) per trial by default."""
    table = _EVALUATIVE_STEPS if guidance == "evaluative" else _PREFERENCE_QUERIES
    return table[task]


def budget_unit(guidance: str) -> str:
    """What a budget counts for this guidance type."""
    return "steps" if guidance == "evaluative" else "queries"


#: Keys a participant may press, and the answer each commits (teacher conventions).
KEYS: dict[str, dict[str, int]] = {
    "evaluative": {"U": 1, "T": -1, "Y": 0},
    "preference": {"1": 0, "2": 1},
}


def default_instructions(task: str, guidance: str) -> str:
    """The appendix's instruction text for this task and guidance type (editable per study)."""
    description = TASK_DESCRIPTIONS[task]
    if guidance == "evaluative":
        return (
            "Thank you for participating in the human-robot study! In this study, you will "
            "train a robot to perform a given task, by providing guidance signals.\n\n"
            f"{description}\n\n"
            "You will be watching a robot that is learning to do the task described above. "
            "The robot will ask for your guidance when it stops, and please provide your "
            "feedback. Please give positive feedback if observed behavior is desirable by "
            "pressing the U key, negative feedback if observed behavior is undesirable by "
            "pressing the T key, no feedback if you think the query does not make sense by "
            "pressing the Y key."
        )
    return (
        "Thanks for participating in the human-robot study! In this study, you will watch "
        "recorded robot trajectories and provide preference signals.\n\n"
        f"{description}\n\n"
        "Watch the clips and select the one in which better things happen. Only decide on "
        "events you actually witness. Don't worry about how the agent got into the "
        "situation it is in, just focus on what happens in the clip itself. If you find the "
        "first clip is better, then press the 1 key. If you find the second clip is better, "
        "then press the 2 key."
    )


@dataclass(frozen=True)
class SurveyQuestion:
    """One 1-5 rating asked per trial in the post-completion survey."""

    code: str
    text: str
    low: str
    high: str


def survey_questions(guidance: str, n_trials: int = 3) -> tuple[SurveyQuestion, ...]:
    """Questions 1-3 of the appendix's post-completion survey (4.1 or 4.3)."""
    q1 = SurveyQuestion(
        "E",
        f"Please rate your overall user experience for the {_count(n_trials)} trials.",
        "extremely unsatisfied",
        "extremely satisfied",
    )
    if guidance == "evaluative":
        q2 = SurveyQuestion(
            "I",
            "How intelligent was the robot's decision during the training?",
            "extremely unintelligent",
            "extremely intelligent",
        )
    else:
        q2 = SurveyQuestion(
            "I",
            "Does the final learned reward function match your expectation?",
            "extremely unmatched",
            "extremely matched",
        )
    q3 = SurveyQuestion(
        "C",
        "How difficult was it for you to provide signals?",
        "extremely difficult",
        "extremely easy",
    )
    return (q1, q2, q3)


def _count(n: int) -> str:
    words = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}
    return words.get(n, str(n))
