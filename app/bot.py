"""A scripted participant: the same HTTP calls as the participant's page, start to thanks.

``teacher``: ``random`` presses random valid keys and gives random ratings; ``oracle``
answers as the synthetic human would where the page's data allows it — a preference
query by the task's true reward weights on the two segments' features, an evaluative
query by the learner's hint when it sends one, and "good" (U) otherwise — and rates
every survey question 4.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

#: How often the bot asks for the state while the robot works (the page: every 0.35 s).
POLL_S = 0.3


class BotError(RuntimeError):
    """The bot could not finish the flow (unknown link, withdrawn, timeout...)."""


@dataclass
class BotReport:
    """What the bot did."""

    token: str
    answers: list[tuple[int, str]] = field(default_factory=list)
    trials: int = 0
    clips_fetched: int = 0
    seconds: float = 0.0


def split_link(url: str, link: str) -> tuple[str, str]:
    """(base url, token) from a full participant link or a bare token."""
    if "/p/" in link:
        base, token = link.split("/p/", 1)
        return (base or url).rstrip("/"), token.strip("/").split("/")[0]
    return url.rstrip("/"), link.strip("/")


def choose_key(
    query: dict[str, Any], teacher: str, rng: random.Random, true_theta: Any = None
) -> str:
    """The key the bot presses for ``query``."""
    keys = query["keys"]
    if teacher == "random":
        return rng.choice(keys)
    hint = query.get("hint")
    if isinstance(hint, str) and hint in keys:
        return hint
    # a query with two segments' feature sums (a comparison): the first key if its clip wins
    if true_theta is not None and query.get("features") and len(keys) == 2:
        fa, fb = query["features"]
        ra = sum(t * f for t, f in zip(true_theta, fa, strict=False))
        rb = sum(t * f for t, f in zip(true_theta, fb, strict=False))
        return keys[0] if ra > rb else keys[1]
    return keys[0]


def _true_theta(task: str) -> Any:
    try:
        from learners.preference import true_theta  # type: ignore[attr-defined]
    except ImportError:
        return None
    try:
        return list(true_theta(task))
    except Exception:  # noqa: BLE001 (an unknown task: fall back to the default key)
        return None


def run_bot(
    url: str,
    link: str,
    teacher: str = "oracle",
    timeout_s: float = 600.0,
    seed: int = 0,
    think_s: float = 0.0,
    comment: str | None = None,
) -> BotReport:
    """Go through the whole flow of one participant link; raise BotError if it cannot.

    ``comment``: the survey comment it submits (default ``bot (<teacher>)``).
    """
    try:
        return _run_bot(url, link, teacher, timeout_s, seed, think_s, comment)
    except httpx.HTTPError as exc:
        raise BotError(f"cannot reach the server at {url}: {exc}") from None


def _run_bot(
    url: str,
    link: str,
    teacher: str,
    timeout_s: float,
    seed: int,
    think_s: float,
    comment: str | None,
) -> BotReport:
    if teacher not in ("oracle", "random"):
        raise BotError("teacher must be 'oracle' or 'random'")
    base, token = split_link(url, link)
    rng = random.Random(seed)
    report = BotReport(token=token)
    start = time.monotonic()
    theta_cache: dict[str, Any] = {}
    with httpx.Client(base_url=base, timeout=30.0) as http:
        page = http.get(f"/p/{token}", headers={"Accept": "text/html"})
        if page.status_code == 404:
            raise BotError(f"unknown participant link {link}")
        page.raise_for_status()
        api = f"/p/{token}/api"
        while True:
            if time.monotonic() - start > timeout_s:
                raise BotError(f"did not finish within {timeout_s:.0f} s")
            state = _json(http.get(f"{api}/state"))
            phase = state["phase"]
            if phase == "instructions":
                _json(http.post(f"{api}/start"))
            elif phase == "trial":
                query = state["query"]
                if query is None and state["trial"]["status"] == "idle":
                    _json(http.post(f"{api}/resume"))  # (a query left unanswered too long)
                    continue
                if query is None:
                    time.sleep(POLL_S)
                    continue
                for clip in query["clips"]:
                    res = http.get(clip)
                    if res.status_code != 200 or res.headers.get("content-type") != "video/mp4":
                        raise BotError(f"clip {clip} not served ({res.status_code})")
                    report.clips_fetched += 1
                if think_s:
                    time.sleep(think_s)
                if query.get("features") and "theta" not in theta_cache:
                    theta_cache["theta"] = _true_theta(state.get("task", ""))
                key = choose_key(query, teacher, rng, theta_cache.get("theta"))
                res = http.post(f"{api}/answer", json={"query_id": query["id"], "key": key})
                if res.status_code == 200:
                    report.answers.append((query["id"], key))
                elif res.status_code != 409:  # 409: the robot moved on already
                    raise BotError(f"answer refused: {res.text}")
            elif phase == "trial_done":
                _json(http.post(f"{api}/next"))
                report.trials += 1
            elif phase == "survey":
                ratings = [
                    {
                        "trial": t,
                        "question": q,
                        "value": rng.randint(1, 5) if teacher == "random" else 4,
                    }
                    for t in range(1, state["n_trials"] + 1)
                    for q in ("E", "I", "C")
                ]
                _json(
                    http.post(
                        f"{api}/survey",
                        json={
                            "ratings": ratings,
                            "comment": f"bot ({teacher})" if comment is None else comment,
                        },
                    )
                )
            elif phase == "done":
                report.seconds = time.monotonic() - start
                return report
            else:
                raise BotError(f"the participant is {phase}; cannot go on")


def _json(res: httpx.Response) -> dict[str, Any]:
    if res.status_code >= 400:
        try:
            detail = res.json().get("detail", res.text)
        except ValueError:
            detail = res.text
        raise BotError(f"{res.request.method} {res.request.url.path}: {res.status_code} {detail}")
    return res.json()
