"""Test-wide settings.

Property-based tests are derandomized by default so that CI is reproducible; to hunt for
new counterexamples, run `HYPOTHESIS_PROFILE=explore make test`.
"""

import os

import pytest
from hypothesis import settings

from simulators.daqmx_grpc.device import PCIE_6738, SimulatedDaqmx
from simulators.daqmx_grpc.server import DaqmxServer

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
