"""Shared fixtures."""
import numba
import pytest


@pytest.fixture
def one_thread():
    """Run the test on one numba thread (bit-reproducible sums), restoring the count afterwards."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)
