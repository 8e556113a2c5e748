"""Shared fixtures and settings of the core test suite."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

from fdm_explorer.config import load_aircraft, load_scenario
from fdm_explorer.envs.explorer import ExplorerEnv

# numba compiles on first call (cached afterwards): no per-example deadline.
settings.register_profile(
    "fdm", deadline=None, max_examples=100, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("thorough", parent=settings.get_profile("fdm"), max_examples=3000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fdm"))

#: Back ends every generic env-level test runs on.
DYNAMICS = ("kinematic", "jsbsim")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "slow: a test that runs long (many or long episodes, "
        "SIGKILL runs, full re-flies, real ground-station peers): "
        "make test leaves it out, make test-slow runs it",
    )
    config.addinivalue_line("markers", "jsbsim: a test that flies the JSBSim back end")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test parametrized with ``dynamics='jsbsim'`` as ``jsbsim``."""
    for item in items:
        params = getattr(item, "callspec", None)
        if params is not None and params.params.get("dynamics") == "jsbsim":
            item.add_marker(pytest.mark.jsbsim)


@pytest.fixture(scope="session")
def scenario():
    """The paper's Explorer scenario as shipped."""
    return load_scenario("explorer")


@pytest.fixture(scope="session")
def profile():
    """The paper's point-mass UCAV profile."""
    return load_aircraft("paper-ucav")


@pytest.fixture
def make_env():
    """Factory of :class:`ExplorerEnv` objects, closed at teardown."""
    envs: list[ExplorerEnv] = []

    def _make(**kwargs) -> ExplorerEnv:
        env = ExplorerEnv(**kwargs)
        envs.append(env)
        return env

    yield _make
    for env in envs:
        env.close()


@pytest.fixture(autouse=True)
def _sigint_handler_is_restored():
    """Each test leaves Ctrl-C as it found it: a SIGINT left ignored in this process would
    be inherited by every console script a later test starts (an ignored signal stays
    ignored across exec), which then could not be interrupted."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    yield
    after = signal.getsignal(signal.SIGINT)
    if after is not before:
        signal.signal(signal.SIGINT, before)
        pytest.fail(f"the test left the SIGINT handler changed ({after!r}, was {before!r})")
