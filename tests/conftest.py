"""Test-wide settings.

Property-based tests are derandomized by default so that CI is reproducible; to hunt for
new counterexamples, run `HYPOTHESIS_PROFILE=explore make test`.

`make test` runs the tests one at a time. `make test-split` runs those marked `realtime`
(`tests.servers.REALTIME`) one at a time, and the others beside them at nice 19 in two
pytest-xdist workers (`--dist loadgroup`). Tests that share one of our module- or
session-scoped fixtures (a recorded run, a sweep) are grouped onto one worker here, so that it
is built once; the `realtime` ones share one group, so that no xdist run serves two rigs at
once; a test's own `xdist_group` mark wins over both.
"""

import inspect
import os
from pathlib import Path

import pytest
from hypothesis import settings

from simulators.daqmx_grpc.device import PCIE_6738, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer
from tests.wheel import build_wheel

settings.register_profile("default", derandomize=True, deadline=None)
settings.register_profile("explore", max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture
def daqmx():
    """A simulated NI-DAQmx driver with a PCIe-6738 as Dev1, on the wall clock."""
    return SimulatedDaqmx({"Dev1": PCIE_6738})


@pytest.fixture
def server(daqmx):
    """`daqmx` behind its gRPC server on a free loopback port."""
    server = DaqmxServer(daqmx).start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def wheel(tmp_path_factory) -> Path:
    """This checkout's wheel, built once for the tests that install it."""
    return build_wheel(tmp_path_factory.mktemp("wheel"))


TESTS = Path(__file__).resolve().parent


def _shared_fixtures(item: pytest.Item) -> str | None:
    """The group of the tests that share `item`'s broadest fixture of ours, if it is broader
    than one test: a session fixture's name, or the module's id."""
    shared: dict[str, set[str]] = {"session": set(), "module": set()}
    for definitions in item._fixtureinfo.name2fixturedefs.values():  # type: ignore[attr-defined]
        definition = definitions[-1]
        scope = definition.scope
        if scope in shared and Path(inspect.getfile(definition.func)).is_relative_to(TESTS):
            shared[scope].add(definition.argname)
    if shared["session"]:
        return "+".join(sorted(shared["session"]))
    if shared["module"]:
        return item.nodeid.split("::")[0]
    return None


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = "realtime" if item.get_closest_marker("realtime") else _shared_fixtures(item)
            if group is not None:
                item.add_marker(pytest.mark.xdist_group(group))
