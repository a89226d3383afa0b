from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.franka.fakes import FakeNetFT


@pytest.fixture
def netft_server() -> Iterator[FakeNetFT]:
    server = FakeNetFT()
    try:
        yield server
    finally:
        server.close()
