"""CPU priority of the station's time-critical processes.

The relay, the robot, the host and the sensor run the control loop: on a busy machine (a
browser, a video call, an antivirus scan next to the station) they must not wait behind
every other program for the CPU. Each asks the kernel for the nice value
``LiveSettings.realtime_nice`` at start-up (-10 by default: about nine times the CPU share
of a normal process under contention). The recorder, the API and the dashboard keep the
normal priority: they are not in the loop and read the relay's journal at their own pace.

Lowering a nice value needs the ``CAP_SYS_NICE`` capability (root, or a service unit with
``Nice=-10`` or ``AmbientCapabilities=CAP_SYS_NICE``). Without it the process keeps its
priority and says so once in its log; nothing else changes.
"""

from __future__ import annotations

import os


def set_nice(target: int) -> str:
    """Ask for nice value ``target`` (-20..19) for this process, if that raises its priority.

    Args:
        target: the nice value wanted (lower = more CPU under contention).

    Returns:
        One line for the process's log: what the priority is now, and why when it is not
        ``target``.

    Raises:
        ValueError: ``target`` outside -20..19.
    """
    if not -20 <= target <= 19:
        raise ValueError(f"a nice value lies in -20..19, got {target}")
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if current <= target:
        return f"CPU priority: nice {current} (asked for {target}; kept the higher priority)"
    try:
        os.setpriority(os.PRIO_PROCESS, 0, target)
    except PermissionError:
        return (
            f"CPU priority: nice {current}, not {target}: not permitted (needs CAP_SYS_NICE, "
            "e.g. Nice= in the service unit); a busy machine can delay the control loop"
        )
    return f"CPU priority: nice {os.getpriority(os.PRIO_PROCESS, 0)}"
