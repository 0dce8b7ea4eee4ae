"""The calibration wizard on the live station: cues drive the sensor, the relay's EMG is recorded.

In relay mode (``DashboardSettings.station == "relay"``, what ``myoreach up`` runs) the EMG is
the station's sensor process's (``myoreach virtual-patient``), not an in-process patient. The
wizard then

- brings the arm to the centre of the region (``move_to``: the robot's own homing motion,
  refused while a stop is latched); there it stays still (outside a pass the robot follows
  no intent), so the patient's hand is where the protocol puts it and the pushes stay
  isometric; the recording starts once the robot reports the handle there;
- tells the virtual patient each cue through the dashboard's
  :class:`~myoreach_dashboard.relay_station.RelayStation`: ``manual_input`` with the cued
  class and the effort of the cued force level (``force / 25 N``), or, in the MVC step, a
  ``manual_input`` naming the muscle (``mvc_muscle``) with the maximal push that loads it;
- records every EMG sample that arrives over the relay (a lossless
  :class:`~myoreach_dashboard.relay_emg.RelayEmgRecorder`), labelled with the cue of its
  time. The clock is the received samples themselves (sample count / fs), so the labels
  stay with the EMG however late it arrives; the patient reacts to a cue after the
  relay's few ms plus the UI refresh (≤ 0.1 s), like a person reading the screen.

The sensor streams in real time, so ``calibration_speedup`` shortens the phases instead of
running faster (phase length / speedup; 1 in clinic). The runs have the interface of the
in-process :class:`~myoreach_dashboard.calibration.ProtocolRun` and
:class:`~myoreach_dashboard.calibration_mvc.MvcTrialRun`.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.patient import ActivationGrid
from myoreach.patient.protocol import PHASE_DURATION, PHASE_SEQUENCE, REGION_HAND_XY
from myoreach.recording import Recording
from myoreach_dashboard.calibration_mvc import (
    MVC_TRIAL_DURATION,
    MvcCue,
    check_muscle,
    mvc_cue_at,
    mvc_push_direction,
    mvc_recording,
    tail_quality,
)
from myoreach_dashboard.emg_quality import ChannelQuality
from myoreach_dashboard.protocol_cues import Cue, check_protocol, cue_at
from myoreach_dashboard.relay_emg import RelayEmgRecorder
from myoreach_dashboard.relay_station import RelayStation

#: Force of the virtual patient at effort 1 [N] (its ``BehaviourStyle.max_force``).
SENSOR_MAX_FORCE = 25.0
#: No EMG sample for this long after the start or the last chunk: the sensor is not streaming.
SILENCE_S = 1.5


class _RelayRecording:
    """What both relay runs share: hold the arm, capture the EMG, keep the sample clock."""

    def __init__(
        self,
        station: RelayStation,
        recorder: RelayEmgRecorder,
        region: str,
        duration: float,
        mains_hz: float,
    ) -> None:
        self.station = station
        self.recorder = recorder
        self.region = region
        self.mains_hz = mains_hz
        self.fs = EMG_FS
        self._total = round(duration * self.fs)
        self._chunks: list[NDArray[np.float32]] = []
        self._n = 0
        self._closed = False
        self._target = np.asarray(REGION_HAND_XY[region], dtype=np.float64)
        self.at_position = False
        """The robot reported the handle at the region's centre: the recording runs."""
        station.move_to(self._target)
        recorder.start()

    @property
    def t(self) -> float:
        """Recording time: received samples / fs [s]."""
        return self._n / self.fs

    @property
    def done(self) -> bool:
        """The recording has all its samples."""
        return self._n >= self._total

    @property
    def fraction(self) -> float:
        """Progress in [0, 1]."""
        return min(1.0, self._n / self._total)

    @property
    def silent(self) -> bool:
        """No EMG has arrived for :data:`SILENCE_S` (the sensor is not streaming)."""
        return time.monotonic() - self.recorder.last_arrival > SILENCE_S

    def _receive(self) -> NDArray[np.float32]:
        """New samples (trimmed to the recording's length); advances the clock. Nothing is
        kept until the handle is at the region's centre."""
        if not self.at_position:
            if not self.station.arrived(self._target):
                self.recorder.take()  # the hand is not where the protocol puts it yet
                return np.zeros((0, N_CHANNELS), dtype=np.float32)
            self.at_position = True
            self.recorder.start()  # the recording's first sample is the first one there
        x = self.recorder.take()[: self._total - self._n]
        if x.shape[0]:
            self._chunks.append(x)
            self._n += x.shape[0]
        return x

    def emg(self) -> NDArray[np.float32]:
        """All samples so far, (n_samples, 11) [V]."""
        if not self._chunks:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        return np.concatenate(self._chunks)

    def tail(self, n_samples: int = 1000) -> NDArray[np.float32]:
        """The last (up to) ``n_samples`` recorded, (n, 11) [V] (each chunk taken holds at
        least one sensor chunk of 50 samples: 50 chunks cover the 0.5 s quality window)."""
        if not self._chunks:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        return np.concatenate(self._chunks[-max(1, n_samples // 20) :])[-n_samples:]

    def quality(self) -> list[ChannelQuality] | None:
        """Quality of the last 0.5 s, or None before 0.5 s are recorded."""
        return tail_quality(self.tail(), self.fs, self.mains_hz)

    def close(self) -> None:
        """Stop: the patient rests (manual rest), the capture ends."""
        if self._closed:
            return
        self._closed = True
        self.recorder.stop()
        self.station.set_manual(0, 0.0)


class RelayProtocolRun(_RelayRecording):
    """The isometric protocol on the live station (see module docstring).

    Args:
        region: ``"L"``, ``"M"`` or ``"R"``.
        force_level: 5, 10, 15, 20 or 25 [N].
        mains_hz: mains frequency of the site (quality check) [Hz].
        station: the dashboard's relay station.
        recorder: the EMG capture (``station.emg_recorder()``).
        phase_duration: length of one of the 17 phases [s] (5 in clinic).
    """

    def __init__(
        self,
        region: str,
        force_level: float,
        mains_hz: float,
        station: RelayStation,
        recorder: RelayEmgRecorder,
        phase_duration: float = PHASE_DURATION,
    ) -> None:
        check_protocol(force_level, region)
        if not phase_duration > 0:
            raise ValueError(f"phase duration must be > 0 s, got {phase_duration}")
        self.force_level = force_level
        self.phase_duration = phase_duration
        self._effort = min(1.0, force_level / SENSOR_MAX_FORCE)
        super().__init__(station, recorder, region, phase_duration * len(PHASE_SEQUENCE), mains_hz)
        self._labels: list[NDArray[np.int8]] = []
        self._command()

    def cue(self) -> Cue:
        """The cue now."""
        return cue_at(self.t, self.force_level, self.phase_duration)

    def _command(self) -> None:
        cue = self.cue()
        if cue.done:
            self.close()
        else:
            self.station.set_manual(cue.cls, self._effort if cue.cls else 0.0)

    def step(self, dt: float) -> Cue:
        """Take the EMG that arrived, label it, and send the cue of the new time (``dt``, the
        wall time since the last call [s], only has to be > 0: the clock is the EMG's)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        first = self._n
        x = self._receive()
        if x.shape[0]:
            phase = (np.arange(first, self._n) / self.fs // self.phase_duration).astype(int)
            seq = np.asarray(PHASE_SEQUENCE, dtype=np.int8)
            self._labels.append(seq[np.minimum(phase, len(PHASE_SEQUENCE) - 1)])
        self._command()
        return self.cue()

    def recording(self) -> Recording:
        """What was recorded so far (label = cue of each sample)."""
        label = np.concatenate(self._labels) if self._labels else np.zeros(0, np.int8)
        return Recording(
            emg=self.emg(),
            label=label,
            fs=self.fs,
            force_level=self.force_level,
            region=self.region,
        )


class RelayMvcTrialRun(_RelayRecording):
    """One muscle's MVC trial on the live station: rest, the MVC request, rest.

    Args:
        muscle: the muscle.
        grid: the virtual patient's activation grid (picks the push that loads the muscle).
        mains_hz: mains frequency of the site [Hz].
        station: the dashboard's relay station.
        recorder: the EMG capture.
        region: where the hand is held (``M``: the workspace centre).
        scale: every cue phase lasts ``scale`` × its clinic length (1 / speedup).
    """

    def __init__(
        self,
        muscle: str,
        grid: ActivationGrid,
        mains_hz: float,
        station: RelayStation,
        recorder: RelayEmgRecorder,
        region: str = "M",
        scale: float = 1.0,
    ) -> None:
        check_muscle(muscle)
        if not scale > 0:
            raise ValueError(f"scale must be > 0, got {scale}")
        self.muscle = muscle
        self.scale = scale
        self.direction = mvc_push_direction(grid, muscle, region)
        super().__init__(station, recorder, region, MVC_TRIAL_DURATION * scale, mains_hz)
        self._command()

    def cue(self) -> MvcCue:
        """The cue now."""
        return mvc_cue_at(self.t, self.muscle, self.scale)

    def _command(self) -> None:
        cue = self.cue()
        if cue.phase == "done":
            self.close()
        elif cue.phase == "contract":
            self.station.request_mvc(self.muscle, self.direction)
        else:
            self.station.set_manual(0, 0.0)

    def step(self, dt: float) -> MvcCue:
        """Take the EMG that arrived and send the cue of the new time (see
        :meth:`RelayProtocolRun.step`)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self._receive()
        self._command()
        return self.cue()

    def recording(self) -> Recording:
        """The trial's EMG so far (label 0, force level 0)."""
        rec = mvc_recording(self.emg(), self.fs)
        return rec
