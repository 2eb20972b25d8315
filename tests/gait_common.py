"""What the walking tests share: go2's URDF from example-robot-data, and one BLAS thread."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_limits

from hinfwalk.errors import InputError
from hinfwalk.model import robots


def require_robots() -> None:
    """Skip the calling test module where example-robot-data (go2's URDF) is not installed."""
    try:
        robots.robots_dir()
    except InputError:
        pytest.skip('example-robot-data is not installed (pip install "hinfwalk[robots]")',
                    allow_module_level=True)


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    """Small matrices: one BLAS thread is faster, and fair to a shared machine."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
