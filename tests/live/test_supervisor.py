"""The supervisor with real child processes: output after the ready line never blocks a child."""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path

from myoreach.live.supervisor import Supervisor

# Ready, then far more stdout than a pipe holds (64 KiB), then a line on stderr, then idle.
CHATTY = (
    "import sys, time\n"
    "print('child ready', flush=True)\n"
    "sys.stdout.write('x' * 500_000); sys.stdout.flush()\n"
    "print('stderr after the flood', file=sys.stderr, flush=True)\n"
    "time.sleep(60)\n"
)


def test_output_after_ready_line_is_drained_to_the_log(tmp_path: Path) -> None:
    async def go() -> tuple[str, int | None]:
        sup = Supervisor(tmp_path / "logs", {})
        child = await sup.start(
            "chatty", ["-c", CHATTY], ready_line="child ready", command=[sys.executable]
        )
        deadline = time.monotonic() + 20
        while "stderr after the flood" not in child.log_path.read_text(errors="replace"):
            assert time.monotonic() < deadline, "the child is blocked on its stdout pipe"
            await asyncio.sleep(0.1)
        codes = await sup.stop_all()
        return child.log_path.read_text(), codes["chatty"]

    log, code = asyncio.run(go())
    assert log.count("x") == 500_000  # all of stdout, nothing overwritten by stderr
    assert "stderr after the flood" in log
    assert code is not None and code != 0  # ended by SIGTERM
