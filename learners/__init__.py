"""Learners that take human guidance: evaluative feedback (EF, DREF) and preferences (DRPL).

They ask for guidance only through :mod:`learners.teacher`; they depend on :mod:`sim` only.
"""
