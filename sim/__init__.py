"""Simulation tasks of the appendix (section 1), their scene graphs, rendering and clips.

Depends on nothing else of ours (the import direction is ``sim`` <- ``learners`` <- ``app``).
"""
