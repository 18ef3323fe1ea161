import os
import tempfile

import pytest
import torch
from system import require_shared_data

# No test writes the user's own session record: every session of the suite (and of the
# commands it runs) that names a patient goes into a scratch record unless it names its own.
os.environ["EETORCH_RECORDS"] = os.path.join(
    tempfile.mkdtemp(prefix="eetorch-records-"), "records.sqlite"
)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Tests marked ``shared_data`` need ``../shared/data`` (tests/system.py): skipped without it
    (before their fixtures read it), failed instead under ``EETORCH_REQUIRE_SHARED=1``."""
    if item.get_closest_marker("shared_data") is not None:
        require_shared_data()


@pytest.fixture(params=[torch.float32, torch.float64], ids=["f32", "f64"])
def dtype(request):
    return request.param


@pytest.fixture
def device():
    return torch.device("cpu")


# The suite is made of many small tensor operations: one thread avoids the thread-pool
# overhead that dominates them on the 2-core CI machines.
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def short_sequence(tmp_path_factory):
    """The first 40 frames of an 8-s lateral raise (320x240), rendered once per session."""
    from eetorch.body import BodyModel
    from eetorch.synth.motions import make_motion
    from eetorch.synth.suite import render_sequence

    body = BodyModel(dtype=torch.float64)
    theta = make_motion("shoulder_abduction", body, fps=25.0)[:40]
    out = tmp_path_factory.mktemp("seq") / "abduction"
    return render_sequence(out, theta, body, name="abduction", progress=False, seed=0)
