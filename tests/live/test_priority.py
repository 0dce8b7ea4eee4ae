"""CPU priority of the time-critical processes: asked for at start-up, and an honest line in
the log when the machine does not permit it (each case in a child process of its own)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from myoreach.live.priority import set_nice


def _child(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    return out.stdout.strip()


def test_a_process_keeps_a_priority_higher_than_asked() -> None:
    out = _child(
        "import os; from myoreach.live.priority import set_nice\n"
        "before = os.getpriority(os.PRIO_PROCESS, 0)\n"
        "print(set_nice(min(19, before + 5))); print(before, os.getpriority(os.PRIO_PROCESS, 0))"
    )
    line, nice = out.splitlines()
    before, after = nice.split()
    assert before == after and "kept the higher priority" in line


_DROP = (  # imports first (root's interpreter may be unreadable to nobody), then drop
    "import os; from myoreach.live.priority import set_nice\n"
    "if os.geteuid() == 0:\n    os.setgid(65534); os.setuid(65534)\n"
)


def test_without_the_capability_the_process_keeps_its_priority_and_says_why() -> None:
    out = _child(
        _DROP + "os.setpriority(os.PRIO_PROCESS, 0, 3)\n"
        "print(set_nice(-5)); print(os.getpriority(os.PRIO_PROCESS, 0))"
    )
    line, nice = out.splitlines()
    assert nice == "3"
    assert "not permitted" in line and "CAP_SYS_NICE" in line


def test_with_the_capability_the_process_gets_the_priority() -> None:
    probe = _child(  # can this machine raise a child's priority at all? (independent of us)
        "import os\ntry:\n    os.setpriority(os.PRIO_PROCESS, 0, -1); print('yes')\n"
        "except PermissionError:\n    print('no')"
    )
    if probe != "yes":
        pytest.skip("this machine does not grant CAP_SYS_NICE to the tests")
    out = _child(  # from nice 0 (a test before may have raised this runner's priority)
        "import os; from myoreach.live.priority import set_nice\n"
        "os.setpriority(os.PRIO_PROCESS, 0, max(0, os.getpriority(os.PRIO_PROCESS, 0)))\n"
        "print(set_nice(-5)); print(os.getpriority(os.PRIO_PROCESS, 0))"
    )
    line, nice = out.splitlines()
    assert nice == "-5" and line == "CPU priority: nice -5"


def test_a_nice_value_outside_the_kernels_range_is_refused() -> None:
    for bad in (-21, 20):
        with pytest.raises(ValueError, match=r"-20\.\.19"):
            set_nice(bad)
