"""JSON documents compared without what changes from run to run."""

from __future__ import annotations


def without_times(doc: object) -> object:
    """``doc`` with every ``time_s`` key of every nested dict dropped.

    >>> without_times({"a": 1, "time_s": 0.2, "b": [{"time_s": 3, "c": 2}]})
    {'a': 1, 'b': [{'c': 2}]}
    """
    if isinstance(doc, dict):
        return {k: without_times(v) for k, v in doc.items() if k != "time_s"}
    if isinstance(doc, list):
        return [without_times(x) for x in doc]
    return doc
