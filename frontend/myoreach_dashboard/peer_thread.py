"""A relay :class:`~myoreach.live.peer.Peer` run in its own thread, for the dashboard's
synchronous code (the viser callbacks and the control thread are not asyncio).

:class:`PeerThread` owns one event loop in one daemon thread. A task group in that loop runs
the peer's link and the owner's receive coroutine; :meth:`publish` hands messages to the loop
from any thread; :meth:`close` cancels the group and joins the thread. Used by
:class:`~myoreach_dashboard.relay_station.RelayStation` and
:class:`~myoreach_dashboard.relay_emg.RelayEmgRecorder`.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable, Coroutine
from typing import Any

from myoreach import protocol as p
from myoreach.live.peer import Peer


class PeerThreadError(RuntimeError):
    """The peer's thread is closed, or the relay could not be reached."""


class PeerThread:
    """Run ``peer`` and ``receive()`` in a task group in a thread of their own.

    Args:
        peer: the relay peer (not yet running).
        receive: coroutine function reading ``peer.recv()`` until cancelled.
        name: thread name.
    """

    def __init__(
        self,
        peer: Peer,
        receive: Callable[[], Coroutine[Any, Any, None]],
        name: str,
    ) -> None:
        self.peer = peer
        self._receive = receive
        self.failure = ""
        """Why the link ended for good (e.g. the relay refused the hello), else empty."""
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        self._ready.wait(5.0)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._main = self._loop.create_task(self._serve())
        self._ready.set()
        try:
            self._loop.run_until_complete(self._main)
        except asyncio.CancelledError:
            pass
        except BaseException as exc:  # the relay refused us (bad token): keep the reason
            cause = exc.exceptions[0] if isinstance(exc, BaseExceptionGroup) else exc
            self.failure = str(cause)
        finally:
            self._loop.close()

    async def _serve(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.peer.run())
            tg.create_task(self._receive())

    @property
    def alive(self) -> bool:
        """The thread still runs (not closed, not failed)."""
        return self._thread.is_alive()

    @property
    def connected(self) -> bool:
        """The link to the relay is up."""
        return self.peer.connected

    def publish(self, msg: p.Message) -> None:
        """Send ``msg`` from any thread.

        Raises:
            PeerThreadError: the thread is closed.
        """
        if not self._thread.is_alive():
            raise PeerThreadError("closed")
        self._loop.call_soon_threadsafe(self.peer.publish, msg)

    def wait_connected(self, timeout: float, what: str) -> None:
        """Block until the link is up; ``what`` names the link in the error.

        Raises:
            PeerThreadError: the thread ended (with :attr:`failure` as the reason) or the link
                was not up within ``timeout`` [s].
        """
        deadline = time.monotonic() + timeout
        while not self.peer.connected:
            if not self._thread.is_alive():
                raise PeerThreadError(f"{what}: {self.failure or 'closed'}")
            if time.monotonic() > deadline:
                raise PeerThreadError(f"{what} not reachable in {timeout} s")
            time.sleep(0.01)

    def close(self) -> None:
        """Leave the relay and stop the thread (idempotent)."""
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._main.cancel)
            self._thread.join(5.0)
