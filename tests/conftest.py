"""Shared pytest fixtures."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return REPO_ROOT


def _shared_dataset(name: str, probe: str) -> Path:
    """``../shared/datasets/<name>``, failing the test if its file ``probe`` is missing."""
    d = SHARED / "datasets" / name
    if not (d / probe).exists():
        pytest.fail(f"real dataset not found at {d}")
    return d


@pytest.fixture(scope="session")
def contraction_intensity_dir() -> Path:
    """The real ContractionIntensity dataset shipped beside the repository (``../shared``)."""
    return _shared_dataset("contraction_intensity", "S1.npz")


@pytest.fixture(scope="session")
def multiday_dir() -> Path:
    """The real MultiDay dataset (days 1–60) shipped beside the repository (``../shared``)."""
    return _shared_dataset("multiday", "D1-60.npz")


@pytest.fixture
def migrated_factory(tmp_path: Path) -> Iterator[sessionmaker[Session]]:
    """Sessions on a fresh SQLite file in ``tmp_path``, migrated to the latest schema by
    Alembic (the way a station's database is made)."""
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    url = f"sqlite:///{tmp_path / 'migrated.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    yield make_session_factory(engine)
    engine.dispose()


# ---------------------------------------------------------------- the machine the run had
# Timing-sensitive tests (the chaos suite) depend on what the machine grants: printed at the
# end of every run, so a failure on another machine (CI) says what that machine was like.

_CAP_SYS_NICE = 23  # capability bit (linux/capability.h)


def _cpu_times() -> list[int]:
    """The aggregate ``cpu`` line of /proc/stat (user nice system idle iowait irq softirq
    steal ...), in clock ticks; empty where there is no /proc."""
    try:
        with open("/proc/stat") as f:
            return [int(v) for v in f.readline().split()[1:]]
    except OSError:
        return []


def _machine_facts(start: list[int]) -> list[str]:
    import os

    facts = [f"cores: {os.cpu_count()}, load average {os.getloadavg()}"]
    try:
        with open("/proc/self/status") as f:
            cap = next(int(line.split()[1], 16) for line in f if line.startswith("CapEff"))
        facts.append(f"CAP_SYS_NICE (the station's CPU priority): {bool(cap >> _CAP_SYS_NICE & 1)}")
    except (OSError, StopIteration):
        pass
    for name, path in (("autogroup", "/proc/sys/kernel/sched_autogroup_enabled"),
                       ("cgroup cpu.max", "/sys/fs/cgroup/cpu.max")):  # fmt: skip
        with contextlib.suppress(OSError):
            facts.append(f"{name}: {Path(path).read_text().strip()}")
    end = _cpu_times()
    if start and len(end) > 7:
        d = [b - a for a, b in zip(start, end, strict=False)]
        total = sum(d[:8]) or 1
        facts.append(f"CPU during the run: busy {100 * (total - d[3] - d[4]) / total:.0f} %, "
                     f"steal {100 * d[7] / total:.1f} %, iowait {100 * d[4] / total:.1f} %")
    return facts


_RUN_START = _cpu_times()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Print what the machine was like during the run."""
    terminalreporter.section("machine")
    for fact in _machine_facts(_RUN_START):
        terminalreporter.write_line(fact)
