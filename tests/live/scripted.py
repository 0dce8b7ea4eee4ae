"""Scripted station peers for the live tests: a robot that follows each pass's start and
reports the pass, a host that says its models are ready, a sensor that streams; and the
station recorder's peer. The thing under test (recorder, station client, API) is real."""

from __future__ import annotations

import asyncio

import numpy as np

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.recorder import SUBSCRIPTIONS
from myoreach.live.relay import Relay
from myoreach.live.robot_service import STATION_RECORDER_NAME
from myoreach.tasks import get_path

from .conftest import TOKEN


class ScriptedStation:
    """Robot, host and sensor peers that do what the real processes do, on cue."""

    def __init__(self, relay: Relay, tg: asyncio.TaskGroup, speed: float = 0.004) -> None:
        self.robot = Peer(relay.url, "robot", TOKEN, subscribe=["session.event"], timeout_s=2)
        self.host = Peer(relay.url, "host", TOKEN, subscribe=["session.event"], timeout_s=2,
                         reconnect=False)  # fmt: skip
        self.sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=2)
        self.api = Peer(relay.url, "api", TOKEN, subscribe=["session.event", "trial.result"],
                        timeout_s=2)  # fmt: skip
        self.speed = speed  # handle step per state [m] (60 states/s)
        self.tasks = {n: tg.create_task(x.run()) for n, x in (
            ("robot", self.robot), ("host", self.host), ("sensor", self.sensor),
            ("api", self.api))}  # fmt: skip
        self.tasks["play"] = tg.create_task(self._play())
        self.emg_index = 0
        self.skip_emg = 0

    async def ready(self) -> None:
        for x in (self.robot, self.host, self.sensor, self.api):
            await x.wait_connected()

    async def _play(self) -> None:
        """The robot walks each pass's path at ``speed`` per state; the host says ready; the
        sensor streams 50-sample chunks at 40 Hz."""
        trial = -1
        points: list[tuple[float, float]] = []
        k = 0
        xy = (0.0, -0.525)
        paused = False
        tick = 0
        while True:
            await asyncio.sleep(1 / 60)
            tick += 1
            while (m := self.robot.recv_nowait()) is not None:
                if isinstance(m, p.SessionStart):
                    self.host.publish(p.HostStatus(session_id=m.session_id, state="ready",
                                                   patient_id=m.patient_id, message="ok"))
                elif isinstance(m, p.TrialStart):
                    path = get_path(m.path)
                    arc = np.arange(0.0, path.length, self.speed)
                    pts = np.column_stack([np.interp(arc, path.arc, path.points[:, 0]),
                                           np.interp(arc, path.arc, path.points[:, 1])])
                    end = (float(path.points[-1][0]), float(path.points[-1][1]))
                    points = [(float(a), float(b)) for a, b in pts] + [end] * 30
                    trial, k, xy = m.index, 0, (m.start_x, m.start_y)
                elif isinstance(m, p.TrialEnd | p.SessionStop | p.SessionEnd):
                    trial = -1
                elif isinstance(m, p.Pause):
                    paused = True
                elif isinstance(m, p.Resume):
                    paused = False
            if trial >= 0 and not paused and k < len(points):
                xy = points[k]
                k += 1
            self.robot.publish(p.RobotState(x=xy[0], y=xy[1], trial=trial, t_state=p.now(),
                                            paused=paused, mode="open-loop"))  # fmt: skip
            if tick % 3 != 0:
                chunk = np.full((50, 11), float(self.emg_index), dtype=np.float32) * 1e-6
                if self.skip_emg:
                    self.emg_index += 50 * self.skip_emg  # samples the sensor never sent
                    self.skip_emg = 0
                self.sensor.publish(p.EmgChunk.from_array(
                    chunk, source="virtual", fs=2000.0, first_index=self.emg_index,
                    t_first=self.emg_index / 2000.0))  # fmt: skip
                self.emg_index += 50

    async def until(self, kind: type, pred=lambda m: True, timeout: float = 30.0) -> p.Message:
        async with asyncio.timeout(timeout):
            while True:
                m = await self.api.recv()
                if isinstance(m, kind) and pred(m):
                    return m

    def start(self, sid: int, passes: int = 1, path: str = "circle") -> None:
        self.api.publish(p.StartSession(session_id=sid, patient_id=1, mode="open-loop",
                                        path=path, passes=passes, by="dr_test"))  # fmt: skip

    def stop(self) -> None:
        for t in self.tasks.values():
            t.cancel()


def recorder_peer(relay: Relay) -> Peer:
    return Peer(relay.url, "recorder", TOKEN, name=STATION_RECORDER_NAME,
                subscribe=SUBSCRIPTIONS, timeout_s=5.0, lossless=True)  # fmt: skip
