import pytest

import casquealer as cq


@pytest.fixture(scope="session")
def poly():
    return cq.BrakeModel.paper("polynomial")


@pytest.fixture(scope="session")
def elasto():
    return cq.BrakeModel.paper("elasto-slip")
