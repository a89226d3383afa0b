from __future__ import annotations

import importlib.util
from collections.abc import Iterator

import pytest

from tests.franka.fakes import FakeNetFT

MISSING_SIM = (
    "franky-control / franky-sim are not installed: pip install -e '.[franka-sim]' "
    "(tools/setup_venv.sh installs them)"
)


@pytest.fixture
def netft_server() -> Iterator[FakeNetFT]:
    server = FakeNetFT()
    try:
        yield server
    finally:
        server.close()


@pytest.fixture(scope="session")
def franky_sim_server() -> Iterator[str]:
    """franky-sim (MuJoCo, headless) serving the libfranka protocol on loopback for the whole session; its
    address."""
    if importlib.util.find_spec("franky") is None or importlib.util.find_spec("franky_sim") is None:
        pytest.skip(MISSING_SIM)
    # Imported here: the optional extra (the skip above names it).
    from franky_sim import SimulationServer
    from franky_sim.mujoco_simulator import MujocoSimulator

    with MujocoSimulator(enable_visualization=False) as sim:
        robot = sim.add_robot()
        with SimulationServer(sim) as server:
            server.run_async()
            # franky-sim binds the first free loopback address (127.0.0.1, 127.0.0.2, ...): the libfranka
            # port is fixed, so a second test session on this machine gets its own address.
            assert robot.hostname is not None and robot.hostname.startswith("127."), robot.hostname
            yield robot.hostname
