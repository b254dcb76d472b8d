"""Hypothesis strategy for STL formula trees over given leaves and intervals, shared by the spec tests."""

from __future__ import annotations

from hypothesis import strategies as st

from spaceval.spec import Always, And, Eventually, Formula, Implies, Not, Or, Until


def formula_trees(leaves: st.SearchStrategy[Formula], intervals: st.SearchStrategy,
                  max_leaves: int) -> st.SearchStrategy[Formula]:
    """Trees of every operator (¬, ∧, ∨, →, F_I, G_I, U_I; ∧/∨ with 2–3 children) over ``leaves``, with the
    temporal operators' intervals drawn from ``intervals``, at most ``max_leaves`` leaves."""
    return st.recursive(
        leaves,
        lambda sub: st.one_of(
            sub.map(Not),
            st.lists(sub, min_size=2, max_size=3).map(lambda a: And(tuple(a))),
            st.lists(sub, min_size=2, max_size=3).map(lambda a: Or(tuple(a))),
            st.tuples(sub, sub).map(lambda ab: Implies(*ab)),
            st.tuples(intervals, sub).map(lambda p: Eventually(*p)),
            st.tuples(intervals, sub).map(lambda p: Always(*p)),
            st.tuples(sub, intervals, sub).map(lambda p: Until(*p)),
        ),
        max_leaves=max_leaves,
    )
