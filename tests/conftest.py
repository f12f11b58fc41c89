import pytest
import torch


def pytest_addoption(parser):
    parser.addoption("--device", default="cpu", help="device to run kernel tests on (cpu or cuda)")


@pytest.fixture
def device(request):
    name = request.config.getoption("--device")
    if name.startswith("cuda") and not torch.cuda.is_available():
        pytest.skip("CUDA requested but not available")
    return torch.device(name)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
