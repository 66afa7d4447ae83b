"""Shared pytest fixtures: the devices every kernel test runs on."""

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no init banner or module-load lines

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


def pytest_generate_tests(metafunc):
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)


@pytest.fixture(scope="session")
def cuda_available() -> bool:
    return wp.is_cuda_available()
