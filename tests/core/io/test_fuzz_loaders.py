"""Property-based fuzzing of every loader: whatever the generated file (tests/helpers/fuzz.py:
a valid file with nasty scalars, removed or added keys, deep nesting, flipped bytes, cut
short), reading it either works or raises collabslam's own error, as one short line.
bench/fuzz_loaders.py runs the same cases by the thousand."""

from __future__ import annotations

import random
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from collabslam.errors import CollabslamError
from tests.helpers.fuzz import LOADERS


@pytest.mark.parametrize("name", sorted(LOADERS))
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(rng=st.randoms(use_true_random=False))
def test_only_collabslam_errors_escape(name: str, rng: random.Random) -> None:
    make, load = LOADERS[name]
    with tempfile.TemporaryDirectory() as folder:
        path = make(rng, Path(folder))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                load(path)
        except CollabslamError as exc:
            line = str(exc)
            assert "\n" not in line and len(line) < 400, line
