"""The live virtual patient: behaviour on a path, closed loop, manual input, streaming EMG."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.manual_input import ManualInput, PatientInputError
from myoreach.patient.virtual_patient import BehaviourStyle, VirtualPatient
from myoreach.tasks import DIRECTIONS, get_path

CALM = BehaviourStyle(wrong_direction_p=0.0, hesitation_rate=0.0)
CENTRE = np.array([0.0, -0.525])


def _rms(x: np.ndarray) -> float:
    """RMS of the most active channel [V]."""
    return float(np.sqrt(np.mean(np.asarray(x, dtype=np.float64) ** 2, axis=0)).max())


def test_reacts_after_a_reaction_time_toward_the_next_point(grid: ActivationGrid) -> None:
    vp = VirtualPatient(seed=1, path=get_path("co-ptp"), grid=grid, style=CALM)
    vp.set_robot_state(CENTRE, np.zeros(2), 0.0)
    first = vp.generate(100)  # 50 ms: too soon to react
    assert vp.intent.cls == 0 and np.linalg.norm(vp.intent.force_xy) < 1e-9
    for _ in range(40):  # 2 s
        vp.generate(100)
        vp.set_robot_state(CENTRE, np.zeros(2), vp.time)
    it = vp.intent
    assert it.cls == 1  # CO-PTP goes forward (+y) first
    assert it.force_xy[1] > 5.0 and abs(it.force_xy[0]) < 1e-9
    assert 0.3 < it.effort < 0.8
    assert _rms(vp.generate(2000)) > 4 * _rms(first)


def test_closed_loop_follows_the_path(grid: ActivationGrid) -> None:
    """A plain admittance robot (v = k F) moved by the patient's own hand force."""
    path = get_path("co-ptp")
    vp = VirtualPatient(seed=2, path=path, grid=grid)
    xy, k, dt = CENTRE.copy(), 0.006, 0.02  # [m/s/N], [s]
    ys = []
    for _ in range(int(8.0 / dt)):
        vp.set_robot_state(xy, k * vp.intent.force_xy, vp.time)
        emg = vp.generate(int(dt * 2000))
        assert emg.shape == (40, 11) and emg.dtype == np.float32
        xy = xy + k * vp.intent.force_xy * dt
        ys.append(xy[1])
    # reached the first target (0.1 m forward) and came back toward the centre
    assert max(ys) > CENTRE[1] + 0.08
    assert vp._tracker is not None and vp._tracker.progress > 0.12


def test_same_seed_same_stream_and_chunks_are_continuous(grid: ActivationGrid) -> None:
    def run(chunks: list[int]) -> np.ndarray:
        vp = VirtualPatient(seed=5, path=get_path("circle"), grid=grid)
        out = []
        for n in chunks:
            vp.set_robot_state(CENTRE + np.array([0.1, 0.0]), np.zeros(2), vp.time)
            out.append(vp.generate(n))
        return np.concatenate(out)

    a, b = run([200] * 20), run([200] * 20)
    np.testing.assert_array_equal(a, b)
    # no jumps at chunk joins beyond what happens inside chunks
    d = np.abs(np.diff(a.astype(np.float64), axis=0))
    joins = d[199::200]
    assert joins.max() < 6 * np.percentile(d, 99.9)


def test_manual_input_overrides_behaviour(grid: ActivationGrid) -> None:
    manual = ManualInput()
    vp = VirtualPatient(seed=3, path=get_path("co-ptp"), grid=grid, manual=manual)
    vp.set_robot_state(CENTRE, np.zeros(2), 0.0)
    rest = vp.generate(2000)
    assert vp.intent.cls == 0
    manual.set(3, 0.6)
    vp.generate(2000)
    it = vp.intent
    assert it.cls == 3
    np.testing.assert_allclose(it.force_xy, 0.6 * 25.0 * DIRECTIONS[3], atol=0.1)
    assert _rms(vp.generate(2000)) > 3 * _rms(rest)
    manual.release()
    vp.generate(2000)
    assert vp.intent.cls == 0 and np.linalg.norm(vp.intent.force_xy) < 0.1
    for bad in [(9, 0.5), (-1, 0.5), (2, 1.5), (2, -0.1)]:
        with pytest.raises(PatientInputError):
            manual.set(*bad)
    assert manual.command.direction == 0


def test_effort_declines_with_session_fatigue(grid: ActivationGrid) -> None:
    style = dataclasses.replace(CALM, effort_sd=0.0, fatigue_time=5.0, fatigue_floor=0.5)
    vp = VirtualPatient(seed=4, path=get_path("co-ptp"), grid=grid, style=style)
    vp.set_robot_state(CENTRE, np.zeros(2), 0.0)
    vp.generate(4000)
    early = vp.intent.effort
    vp.generate(40000)  # 20 s pushing against a robot that does not move
    late = vp.intent.effort
    assert early == pytest.approx(0.5 * (0.5 + 0.5 * np.exp(-1.7 / 5.0)), abs=0.05)
    assert late < 0.8 * early


def test_wrong_directions_and_hesitations_happen_sometimes(grid: ActivationGrid) -> None:
    style = dataclasses.replace(BehaviourStyle(), wrong_direction_p=0.5, hesitation_rate=1.0)
    vp = VirtualPatient(seed=6, grid=grid, style=style, path=get_path("co-ptp"))
    seen = set()
    for i in range(200):  # 10 s, the target flips between ahead and behind every second
        target = CENTRE + np.array([0.0, 0.05 if (i // 20) % 2 == 0 else -0.05])
        vp.set_robot_state(CENTRE, np.zeros(2), vp.time)
        vp.set_target(target)
        vp.generate(100)
        seen.add(vp.intent.cls)
    assert {1, 5} <= seen
    assert seen & {2, 4, 6, 8}  # a neighbouring, wrong direction was tried
    assert 0 in seen


def test_bad_robot_state_is_refused(grid: ActivationGrid) -> None:
    vp = VirtualPatient(seed=1, grid=grid)
    with pytest.raises(PatientInputError):
        vp.set_target([0.0, np.inf])
    with pytest.raises(PatientInputError):
        vp.set_robot_state([np.nan, 0.0], [0.0, 0.0], 0.0)
    with pytest.raises(PatientInputError):
        vp.generate(-1)


def test_live_emg_matches_the_protocol_recordings_of_the_same_person(
    grid: ActivationGrid,
) -> None:
    """A classifier trained on synth-protocol data must see the same signals live."""
    from myoreach.patient.protocol import ProtocolSynthesizer

    rec = ProtocolSynthesizer(subject=2, seed=9, grid=grid).isometric(
        15.0, "M", 1, classes=(0, 3), phase_duration=3.0
    )
    protocol = np.sqrt(np.mean(rec.emg[int(4.5 * 2000) :].astype(np.float64) ** 2, axis=0))
    manual = ManualInput()
    vp = VirtualPatient(seed=9, subject=2, date_group=1, grid=grid, manual=manual)
    vp.set_robot_state(CENTRE, np.zeros(2), 0.0)
    manual.set(3, 15.0 / 25.0)
    vp.generate(2000)
    live = np.sqrt(np.mean(vp.generate(3000).astype(np.float64) ** 2, axis=0))
    active = protocol > 2 * np.median(protocol)
    assert active.sum() >= 2
    ratio = live[active] / protocol[active]
    assert np.all((ratio > 0.6) & (ratio < 1.6))


def _channel_rms(x: np.ndarray) -> np.ndarray:
    """RMS per channel (11,) [V]."""
    return np.sqrt(np.mean(np.asarray(x, dtype=np.float64) ** 2, axis=0))


@pytest.mark.parametrize("muscle", ["biceps_brachii", "supraspinatus", "infraspinatus"])
def test_mvc_request_drives_that_muscle_to_full_activation(
    grid: ActivationGrid, muscle: str
) -> None:
    """An MVC request (the calibration wizard over the relay) is the protocol's MVC pattern:
    the named muscle at full activation, far above what the plain maximal push gives it."""
    from myoreach.channels import CHANNEL_NAMES

    i = CHANNEL_NAMES.index(muscle)
    push, mvc = ManualInput(), ManualInput()
    a = VirtualPatient(seed=5, grid=grid, manual=push)
    b = VirtualPatient(seed=5, grid=grid, manual=mvc)
    for vp in (a, b):
        vp.set_robot_state(CENTRE, np.zeros(2), 0.0)
    rest = _channel_rms(b.generate(2000))
    push.set(3, 1.0)
    cmd = mvc.set(3, 1.0, mvc_muscle=muscle)
    assert cmd.mvc_muscle == muscle
    a.generate(1000)  # the rise (force time constant)
    b.generate(1000)
    rms_push = _channel_rms(a.generate(4000))
    rms_mvc = _channel_rms(b.generate(4000))
    assert rms_mvc[i] > 10 * rest[i]
    assert rms_mvc[i] > 2 * rms_push[i], (rms_mvc[i], rms_push[i])
    # relative to its own rest level, the named muscle is the most active channel
    assert int(np.argmax(rms_mvc / rest)) == i
    mvc.release()
    b.generate(2000)
    assert _channel_rms(b.generate(2000))[i] < 2 * rest[i]


def test_mvc_request_of_an_unknown_muscle_is_refused(grid: ActivationGrid) -> None:
    manual = ManualInput()
    manual.set(2, 0.5)
    with pytest.raises(PatientInputError, match="unknown muscle"):
        manual.set(3, 1.0, mvc_muscle="deltoid")
    assert manual.command.direction == 2 and manual.command.mvc_muscle == ""


def test_every_change_of_what_the_patient_pushes_toward_is_logged_with_its_time(
    grid: ActivationGrid,
) -> None:
    """The log the live chain's response is measured from: each change once, in time
    order, at the control step the force starts toward the new class."""
    path = get_path("co-ptp")
    vp = VirtualPatient(seed=2, path=path, grid=grid)
    xy, k, dt = CENTRE.copy(), 0.006, 0.02
    seen = []  # the patient's clock after each chunk in which the log grew
    for _ in range(int(8.0 / dt)):
        vp.set_robot_state(xy, k * vp.intent.force_xy, vp.time)
        before = vp.n_intent_changes
        vp.generate(int(dt * 2000))
        xy = xy + k * vp.intent.force_xy * dt
        if vp.n_intent_changes > before:
            seen.append(vp.time)
    log = list(vp.intent_changes)
    assert len(log) == vp.n_intent_changes >= 3  # out, back, out again at least
    times = [t for t, _ in log]
    assert times == sorted(times) and times[0] > 0.1  # after a reaction time
    assert all(a[1] != b[1] for a, b in itertools.pairwise(log))  # changes only
    assert log[0][1] == 1  # CO-PTP goes forward first
    # each change happened within the chunk after which it was first seen
    assert all(any(s - dt - 1e-9 <= t <= s + 1e-9 for s in seen) for t in times)
