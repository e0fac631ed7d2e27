"""Shared fixtures and the hypothesis profile (derandomized: the same examples every run)."""

from __future__ import annotations

import pytest
from hypothesis import settings

from hoseprint import Robot

settings.register_profile("hoseprint", derandomize=True, deadline=None, max_examples=200)
settings.load_profile("hoseprint")


@pytest.fixture(scope="session")
def prototype() -> Robot:
    return Robot.prototype()
