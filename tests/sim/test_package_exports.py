"""The robot package's public names load on first use, and the CLI starts without MuJoCo."""

from __future__ import annotations

import subprocess
import sys

import pytest

import myoreach_sim


def test_every_public_name_resolves_to_its_module() -> None:
    assert sorted(myoreach_sim.__all__) == sorted(myoreach_sim._MODULE_OF)
    for name in myoreach_sim.__all__:
        value = getattr(myoreach_sim, name)
        module = f"myoreach_sim.{myoreach_sim._MODULE_OF[name]}"
        assert getattr(sys.modules[module], name) is value
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = myoreach_sim.Nope  # type: ignore[attr-defined]


def test_the_command_line_starts_without_loading_physics() -> None:
    code = (
        "import sys, myoreach.cli.main; "
        "print(sorted(m for m in ('mujoco', 'pinocchio') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]", out.stdout
