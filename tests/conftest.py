import pytest
import torch


@pytest.fixture(params=[torch.float32, torch.float64], ids=["f32", "f64"])
def dtype(request):
    return request.param


@pytest.fixture
def device():
    return torch.device("cpu")


# The suite is made of many small tensor operations: one thread avoids the thread-pool
# overhead that dominates them on the 2-core CI machines.
torch.set_num_threads(1)
