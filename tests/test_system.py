"""tests/system.py: a missing system program skips, or fails where the environment requires it."""

from __future__ import annotations

import sys

import pytest
from system import required, system_program


def test_present_program_is_found():
    exe = system_program((f"no-such-program-{id(sys)}", "python3", "python"), "EETORCH_X", "python")
    assert exe.endswith(("python3", "python"))


def test_missing_program_skips_with_its_name(monkeypatch):
    monkeypatch.delenv("EETORCH_REQUIRE_X", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-such-program-xyz"):
        system_program(("no-such-program-xyz",), "EETORCH_REQUIRE_X", "a program")


@pytest.mark.parametrize("value", ["1", "true", "YES"])
def test_missing_program_fails_when_required(monkeypatch, value):
    monkeypatch.setenv("EETORCH_REQUIRE_X", value)
    assert required("EETORCH_REQUIRE_X")
    with pytest.raises(pytest.fail.Exception, match="EETORCH_REQUIRE_X=1 requires it"):
        system_program(("no-such-program-xyz",), "EETORCH_REQUIRE_X", "a program")


def test_zero_does_not_require(monkeypatch):
    monkeypatch.setenv("EETORCH_REQUIRE_X", "0")
    assert not required("EETORCH_REQUIRE_X")


def test_missing_shared_data_skips_or_fails_when_required(monkeypatch, tmp_path):
    import system

    monkeypatch.setattr(system, "SHARED_BVH", tmp_path / "nowhere")
    monkeypatch.delenv("EETORCH_REQUIRE_SHARED", raising=False)
    with pytest.raises(pytest.skip.Exception, match="shared motion-capture clips"):
        system.require_shared_data()
    monkeypatch.setenv("EETORCH_REQUIRE_SHARED", "1")
    with pytest.raises(pytest.fail.Exception, match="EETORCH_REQUIRE_SHARED=1 requires them"):
        system.require_shared_data()
    (tmp_path / "nowhere").mkdir()
    (tmp_path / "nowhere" / "a.bvh").write_text("HIERARCHY")
    monkeypatch.setattr(system, "SHARED_BVH", tmp_path / "nowhere")
    system.require_shared_data()  # present: nothing raised
