"""The calibration wizard in relay mode: a real relay and a real virtual-patient sensor process on
127.0.0.1; the wizard's cues drive the sensor (manual_input), the EMG recorded is what arrived
over the relay."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from myoreach import protocol as p
from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.live.session_runner import free_port
from myoreach.patient.protocol import REGION_HAND_XY
from myoreach_dashboard.calibration_mvc import MvcCalibration, mvc_push_direction
from myoreach_dashboard.calibration_relay import RelayMvcTrialRun, RelayProtocolRun
from myoreach_dashboard.emg_quality import check_quality
from myoreach_dashboard.patient_emg import PatientEmg
from myoreach_dashboard.relay_emg import RelayEmgError, RelayEmgRecorder
from myoreach_dashboard.relay_station import RelayStation

from .station_processes import station_processes

TOKEN = "station-secret"
#: calibration_speedup 5: 1 s phases, a 17 s protocol. The sensor's patient turns to a cue
#: when the cue reaches it, after the EMG it answers reached the dashboard: its pushes lag the
#: labels by that round trip. The loudness check reads the second half of each phase, so it
#: holds for a lag up to half a phase (0.5 s phases failed once on a loaded CI machine).
PHASE = 1.0


def test_manual_input_mvc_field_round_trips() -> None:
    msg = p.ManualInput(direction=3, effort=1.0, mvc_muscle="middle_deltoid", seq=4)
    assert p.decode(p.encode(msg)) == msg
    assert p.decode(p.encode(p.ManualInput(direction=2))).mvc_muscle == ""  # default: no MVC


def test_recorder_without_relay_reports() -> None:
    with RelayEmgRecorder(f"ws://127.0.0.1:{free_port()}", TOKEN) as rec:
        with pytest.raises(RelayEmgError, match="not reachable"):
            rec.wait_connected(0.3)
        assert rec.take().shape == (0, 11)


def test_mvc_request_is_checked_before_anything_is_sent() -> None:
    with RelayStation(f"ws://127.0.0.1:{free_port()}", TOKEN) as st:
        with pytest.raises(ValueError, match="unknown muscle"):
            st.request_mvc("deltoid", 3)
        with pytest.raises(ValueError, match="direction"):
            st.request_mvc("biceps_brachii", 0)  # rest is no MVC
        assert len(st._peer._outbox) == 0  # nothing queued for the relay


@pytest.fixture(scope="module")
def live_sensor(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Relay and virtual-patient sensor as real processes; yields the relay URL."""
    d = tmp_path_factory.mktemp("calibration_relay")
    with station_processes(
        d, f"sqlite:///{d / 'myoreach.db'}", TOKEN,
        [
            ["robot-process", "--mode", "open-loop"],
            ["virtual-patient", "--path", "circle", "--wait-for-trial"],
        ],
    ) as url:  # fmt: skip
        yield url


@pytest.fixture(scope="module")
def relay_station(live_sensor: str) -> Iterator[RelayStation]:
    with RelayStation(live_sensor, TOKEN, timeout_s=1.0) as st:
        st.wait_connected(10)
        deadline = time.monotonic() + 60
        # the sensor builds its grid on first start; the robot loads MuJoCo
        while not (st.peer_alive("sensor") and st.mode is not None):
            assert time.monotonic() < deadline, "the sensor or the robot did not join"
            time.sleep(0.05)
        yield st


def _run(run: RelayProtocolRun | RelayMvcTrialRun, timeout: float) -> list:
    """Step ``run`` to its end; the station states seen during the run's second half."""
    deadline = time.monotonic() + timeout
    states = []
    while not run.done:
        assert time.monotonic() < deadline, f"only {run.t:.2f} s of EMG arrived"
        time.sleep(0.02)
        run.step(0.02)
        if run.fraction > 0.5:
            states.append(run.station.state())
    run.close()
    return states


@pytest.mark.slow
def test_protocol_over_the_relay_records_the_sensor_emg_under_the_cues(
    relay_station: RelayStation, grid
) -> None:
    with relay_station.emg_recorder() as recorder:
        recorder.wait_connected(5)
        run = RelayProtocolRun("L", 25.0, 50.0, relay_station, recorder, phase_duration=PHASE)
        assert run.cue().cls == 0 and run.cue().text().startswith("0 rest")
        states = _run(run, 80)
        rec = run.recording()
        q = run.quality()
        sources, lost, first = recorder.sources, recorder.lost, recorder.first_index
    n_phase = round(PHASE * EMG_FS)
    assert rec.emg.shape == (17 * n_phase, 11) and rec.emg.dtype == np.float32
    assert (rec.region, rec.force_level) == ("L", 25.0)
    # the robot brought the handle to the centre of region L and it stayed there, still,
    # while the patient pushed (outside a pass the robot follows no intent)
    assert states and all(st.safety == "ok" and st.intent == 0 for st in states)
    xy = np.array([st.handle_xy for st in states])
    np.testing.assert_allclose(xy, np.tile(REGION_HAND_XY["L"], (len(xy), 1)), atol=5e-3)
    # labels follow the cues, phase by phase
    phases = rec.label.reshape(17, n_phase)
    assert np.all(phases == phases[:, :1])
    assert phases[:, 0].tolist() == [0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0]
    # the EMG is the sensor process's, received over the relay without a gap
    assert sources == {"virtual"} and lost == 0 and first is not None
    assert q is not None and len(q) == 11
    # ... of the sensor's own patient (seed 0): its electrodes pick up the most mains hum on
    # the same channel as an in-process patient of seed 0 does at rest
    hum = [c.mains_rms for c in check_quality(rec.emg[:n_phase], EMG_FS, 50.0)]
    ref = [c.mains_rms for c in check_quality(PatientEmg(grid, seed=0).chunk(0, 0.0, n_phase),
                                              EMG_FS, 50.0)]  # fmt: skip
    assert int(np.argmax(hum)) == int(np.argmax(ref)), (hum, ref)
    # ... and the patient followed the cues: the second half of each push is louder than the
    # second half of the rests on its busiest channel (25 N pushes, the sensor's patient)
    x = rec.emg.astype(np.float64).reshape(17, n_phase, 11)[:, n_phase // 2 :]
    rms = np.sqrt(np.mean(x**2, axis=1))
    rest = rms[0::2].mean(axis=0)
    ratios = [float((rms[k] / rest).max()) for k in range(1, 17, 2)]
    print("push / rest rms, classes 1..8:", np.round(ratios, 1))
    assert min(ratios) > 1.5, ratios


@pytest.mark.slow
def test_mvc_trial_over_the_relay(relay_station: RelayStation, grid) -> None:
    muscle = "middle_deltoid"
    cal = MvcCalibration(50.0)
    with relay_station.emg_recorder() as recorder:
        recorder.wait_connected(5)
        run = RelayMvcTrialRun(muscle, grid, 50.0, relay_station, recorder, scale=0.5)
        assert run.direction == mvc_push_direction(grid, muscle)
        assert run.cue().phase == "ready"
        _run(run, 30)
        rec = run.recording()
        assert recorder.sources == {"virtual"} and recorder.lost == 0
    assert rec.emg.shape == (round(3.0 * EMG_FS), 11)
    assert rec.label.max() == 0 and rec.force_level == 0.0
    ratio = cal.accept(muscle, rec, scale=0.5)
    print(f"relay MVC trial of the {muscle}: contraction / rest = {ratio:.1f}")
    # a true MVC of the muscle (the sensor's VirtualPatient streams the MVC pattern): about
    # 150; the maximal 25 N push alone, which a sensor ignoring mvc_muscle performs, gave 41-52
    assert ratio > 80.0, ratio
    res = cal.result()
    i = CHANNEL_NAMES.index(muscle)
    assert res.measured[i] and res.measured.sum() == 1
    assert res.mvc[i] > 0
