"""Fixtures of the sword tests."""

import pytest

from sword_toy import toy_take


@pytest.fixture(scope="session")
def toy_takes():
    return [toy_take(s) for s in range(4)]
