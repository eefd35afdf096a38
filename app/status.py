"""The states a participant and a trial pass through, as enums (stored as their text).

``StrEnum`` members compare equal to their text, so rows, JSON and the page's script see
plain strings ("running"), and a typo in the code is a NameError instead of a silent
mismatch.
"""

from __future__ import annotations

from enum import StrEnum


class Phase(StrEnum):
    """Where a participant is (``Participant.phase``; the page also shows ``TRIAL_DONE``)."""

    INSTRUCTIONS = "instructions"
    TRIAL = "trial"
    TRIAL_DONE = "trial_done"  # a view, never stored: the current trial has finished
    SURVEY = "survey"
    DONE = "done"
    WITHDRAWN = "withdrawn"


class TrialStatus(StrEnum):
    """Where a trial is (``Trial.status``).

    PENDING not reached; QUEUED waiting for a worker slot; RUNNING; PAUSED its participant
    went away (resumes on their return); IDLE its query went unanswered too long, the page
    perhaps open (resumes on the participant's key, ``flow.resume``); DONE; FAILED;
    CANCELLED (withdrawn).
    """

    PENDING = "pending"
    QUEUED = "queued"
    RUNNING = "running"
    PAUSED = "paused"
    IDLE = "idle"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"
