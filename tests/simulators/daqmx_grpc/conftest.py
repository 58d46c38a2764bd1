"""nidaqmx tasks (the real package, through its gRPC interpreter) on the simulated device's
server (`daqmx` and `server`, from tests/conftest.py)."""

import pytest

from drivers.nidaq import grpc_task_factory


@pytest.fixture
def new_task(server):
    """nidaqmx.Task on the server; every task made is closed at the end."""
    factory, close_channel = grpc_task_factory(server.address)
    tasks = []

    def make():
        tasks.append(factory())
        return tasks[-1]

    yield make
    for task in tasks:
        task.close()
    close_channel()
