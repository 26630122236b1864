import pytest

from design.machine_design import design_machine
from design.timing import velocity_model
from machine.model import load_machine
from tests import paper


@pytest.fixture(scope="session")
def machine():
    return load_machine()


@pytest.fixture(scope="session")
def machine_design(machine):
    return design_machine(machine)


@pytest.fixture(scope="session")
def vx():
    return velocity_model(paper.V_X_NUM, paper.V_X_DEN, 1e-3)


@pytest.fixture(scope="session")
def vy():
    return velocity_model(paper.V_Y_NUM, paper.V_Y_DEN, 1e-3)
