"""Lab Streaming Layer: an EMG outlet for recordings and an inlet :class:`EmgSource`.

LSL discovers streams by UDP multicast. MyoReach keeps that traffic on the machine: before
the first LSL call of a process, :func:`use_local_lsl` points liblsl (env ``LSLAPICFG``,
read once per process by liblsl's ``api_config``) at a configuration with ``ResolveScope =
machine`` (multicast group 127.0.0.1 only, TTL 0), IPv6 off and ``KnownPeers =
{127.0.0.1}``, under a session id of its own so that other LSL streams on the machine are
not mixed in.

EMG inside the station is in volts. An amplifier's stream declares its channels' unit in
its description (``desc/channels/channel/unit``, the XDF convention): :func:`check_stream`
accepts V, mV and uV (:func:`volts_per_unit`) and refuses any other unit, channels that
disagree, and a stream that declares none unless the operator states it; :class:`LslSource`
scales the samples to volts. :func:`find_streams` lists what this machine offers.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.live.emg_source import ChunkError, SampleChunk, validate_chunk
from myoreach.recording import Recording

if TYPE_CHECKING:
    from myoreach.live.settings import LiveSettings

#: Name of the stream ``myoreach replay --lsl`` publishes and the LSL source looks for.
DEFAULT_STREAM_NAME: Final[str] = "MyoReach-EMG"
LSL_SESSION_ID: Final[str] = "myoreach"

LOCAL_LSL_CONFIG: Final[str] = f"""\
; written by myoreach: keep LSL discovery on this machine
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
[lab]
SessionID = {LSL_SESSION_ID}
KnownPeers = {{127.0.0.1}}
[log]
level = -3
"""


class LslError(RuntimeError):
    """No matching LSL stream, or the stream was lost."""


class LslUnitError(ChunkError):
    """A unit the station cannot turn into volts."""


#: Unit symbols, matched exactly (``MV`` would be megavolts), to volts per unit [V].
_UNIT_SYMBOLS: Final[dict[str, float]] = {
    "V": 1.0,
    "mV": 1e-3,
    "uV": 1e-6,
    "\u00b5V": 1e-6,  # micro sign
    "\u03bcV": 1e-6,  # Greek small mu
}
#: Unit names, in any case, to volts per unit [V].
_UNIT_WORDS: Final[dict[str, float]] = {
    "volt": 1.0,
    "volts": 1.0,
    "millivolt": 1e-3,
    "millivolts": 1e-3,
    "microvolt": 1e-6,
    "microvolts": 1e-6,
}
#: The units the station accepts, for messages.
ACCEPTED_UNITS: Final[str] = "V (volts), mV (millivolts), uV or \u00b5V (microvolts)"

#: Names of liblsl's channel formats (``StreamInfo.channel_format()``).
_FORMATS: Final[dict[int, str]] = {
    1: "float32", 2: "double64", 3: "string", 4: "int32", 5: "int16", 6: "int8", 7: "int64",
}  # fmt: skip
_FLOAT_FORMATS: Final[frozenset[int]] = frozenset({1, 2})


def volts_per_unit(unit: str) -> float:
    """The factor that turns values in ``unit`` into volts [V per unit].

    Accepts V/volt(s), mV/millivolt(s) and uV/\u00b5V/microvolt(s); surrounding blanks are
    ignored, symbols are case-sensitive (``MV`` is megavolts), names are not.

    Raises:
        LslUnitError: any other unit (the message lists the accepted ones).
    """
    text = unit.strip()
    scale = _UNIT_SYMBOLS.get(text, _UNIT_WORDS.get(text.lower()))
    if scale is None:
        raise LslUnitError(f"unit {unit!r} is not one the station converts to volts;"
                           f" accepted: {ACCEPTED_UNITS}")  # fmt: skip
    return scale


def channel_units(info: Any) -> list[str]:
    """Each channel's declared unit in an LSL stream's description, in channel order.

    Args:
        info: a ``pylsl.StreamInfo`` with its description (``StreamInlet.info()``: a
            resolved info has none).

    Returns:
        ``desc/channels/channel/unit`` of every ``channel`` element, stripped (``""`` for a
        channel without one); ``[]`` when the description lists no channel.
    """
    units: list[str] = []
    channel = info.desc().child("channels").child("channel")
    while not channel.empty():
        units.append(str(channel.child_value("unit")).strip())
        channel = channel.next_sibling("channel")
    return units


@dataclass(frozen=True)
class StreamCheck:
    """One LSL stream as the station sees it, and whether it can feed the station.

    Attributes:
        name: stream name.
        type: stream type (``EMG`` usually).
        source_id: the outlet's source id.
        hostname: the machine of the outlet.
        n_channels: channel count.
        fs: nominal sampling rate [Hz].
        channel_format: ``float32``, ``double64``, ``int16``...
        unit: the unit of its samples: declared by the stream, or stated by the operator
            when the stream declares none (``""``: unknown).
        unit_stated: ``unit`` is the operator's (``--emg-unit``), not the stream's.
        scale: volts per stream unit [V] (0.0: unknown).
        problems: why the station cannot use it, each saying what to change (empty: usable).
    """

    name: str
    type: str
    source_id: str
    hostname: str
    n_channels: int
    fs: float
    channel_format: str
    unit: str
    unit_stated: bool
    scale: float
    problems: tuple[str, ...]

    @property
    def usable(self) -> bool:
        """The station can take its EMG as it is."""
        return not self.problems

    @property
    def reason(self) -> str:
        """Every problem in one line (``""`` when usable)."""
        return "; ".join(self.problems)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able fields, with ``usable`` and ``reason``."""
        return {**asdict(self), "problems": list(self.problems), "usable": self.usable,
                "reason": self.reason}  # fmt: skip


def _stream_unit(
    name: str, units: list[str], count: int, stated: str | None
) -> tuple[str, bool, float, list[str]]:
    """The unit of a stream's samples: (unit, stated by the operator, volts per unit, problems)."""
    stated_scale = volts_per_unit(stated) if stated is not None else None
    declared = [u for u in units if u]
    if not declared:
        if stated is None or stated_scale is None:
            return "", False, 0.0, [
                f"LSL stream {name!r} declares no channel unit: state the unit of its samples"
                " with --emg-unit V, mV or uV, or make the amplifier declare it"
            ]  # fmt: skip
        return stated.strip(), True, stated_scale, []
    if len(declared) != count:
        return "", False, 0.0, [
            f"LSL stream {name!r} declares a unit for {len(declared)} of its {count} channels:"
            " make every channel declare the same unit"
        ]  # fmt: skip
    scales: dict[str, float] = {}
    for unit in dict.fromkeys(declared):
        try:
            scales[unit] = volts_per_unit(unit)
        except LslUnitError:
            return unit, False, 0.0, [
                f"LSL stream {name!r} declares unit {unit!r}, not a voltage the station"
                f" converts (accepted: {ACCEPTED_UNITS}): set the amplifier to send EMG in"
                " V, mV or uV"
            ]  # fmt: skip
    if len(set(scales.values())) > 1:
        return "", False, 0.0, [
            f"LSL stream {name!r}: its channels disagree on the unit"
            f" ({', '.join(repr(u) for u in scales)}): make every channel send the same unit"
        ]  # fmt: skip
    unit, scale = next(iter(scales.items()))
    if stated_scale is not None and stated_scale != scale:
        return unit, False, scale, [
            f"LSL stream {name!r} declares unit {unit!r} but --emg-unit {stated!r} was given:"
            " drop --emg-unit (the stream's own unit is used) or correct the amplifier"
        ]  # fmt: skip
    return unit, False, scale, []


def check_stream(
    info: Any,
    *,
    unit: str | None = None,
    expected_fs: float = EMG_FS,
    n_channels: int = N_CHANNELS,
) -> StreamCheck:
    """Whether an LSL stream can feed the station: channel count, rate, format and unit.

    Args:
        info: a ``pylsl.StreamInfo`` with its description (``StreamInlet.info()``).
        unit: the unit the operator states (``--emg-unit``); used only when the stream
            declares none, refused when it contradicts the declared one.
        expected_fs: rate the pipeline runs at [Hz].
        n_channels: channel count the pipeline expects.

    Raises:
        LslUnitError: ``unit`` itself is not an accepted unit.
    """
    name = str(info.name())
    count = int(info.channel_count())
    fs = float(info.nominal_srate())
    fmt = int(info.channel_format())
    problems: list[str] = []
    if count != n_channels:
        problems.append(f"LSL stream {name!r} has {count} channels, expected {n_channels}:"
                        f" set the amplifier to stream its {n_channels} EMG channels"
                        " (and nothing else) in this stream")  # fmt: skip
    if not np.isclose(fs, expected_fs, rtol=1e-6, atol=0.0):
        problems.append(f"LSL stream {name!r} runs at {fs} Hz, expected {expected_fs} Hz:"
                        f" set the amplifier's sampling rate to {expected_fs:g} Hz")  # fmt: skip
    if fmt not in _FLOAT_FORMATS:
        problems.append(f"LSL stream {name!r} is not a floating-point stream"
                        f" ({_FORMATS.get(fmt, str(fmt))}): set its channel format to float32"
                        " (or double64), in physical units")  # fmt: skip
    stream_unit, stated, scale, unit_problems = _stream_unit(name, channel_units(info), count, unit)
    problems += unit_problems
    return StreamCheck(
        name=name, type=str(info.type()), source_id=str(info.source_id()),
        hostname=str(info.hostname()), n_channels=count, fs=fs,
        channel_format=_FORMATS.get(fmt, str(fmt)), unit=stream_unit, unit_stated=stated,
        scale=scale, problems=tuple(problems),
    )  # fmt: skip


def station_lsl_config(settings: LiveSettings) -> Path:
    """The ``lsl_api.cfg`` the station's processes use: ``settings.lsl_config``, else the
    machine-local one in the data directory."""
    if settings.lsl_config:
        return Path(settings.lsl_config)
    return settings.data_dir / "lsl_api.cfg"


def write_local_lsl_config(path: Path) -> Path:
    """Write the machine-local ``lsl_api.cfg`` to ``path`` (parents created) and return it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != LOCAL_LSL_CONFIG:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(LOCAL_LSL_CONFIG)
        tmp.replace(path)
    return path


def use_local_lsl(config_path: Path) -> Path:
    """Make this process's liblsl use the configuration at ``config_path``.

    Writes the machine-local configuration there if the file does not exist. Must run
    before the process's first LSL call (liblsl reads its configuration once).
    """
    config_path = Path(config_path)
    if not config_path.exists():
        write_local_lsl_config(config_path)
    os.environ["LSLAPICFG"] = str(config_path.resolve())
    return config_path


def _pylsl() -> Any:
    import pylsl  # imported late: LSLAPICFG must be set first

    return pylsl


class LslOutlet:
    """An 11-channel float32 EMG outlet; its samples are in volts, and it says so.

    Args:
        name: stream name.
        fs: nominal rate [Hz].
        n_channels: channel count.
        source_id: LSL source id (lets inlets recover a restarted outlet).
        unit: the unit every channel declares in the description.
    """

    def __init__(
        self,
        name: str = DEFAULT_STREAM_NAME,
        fs: float = EMG_FS,
        n_channels: int = N_CHANNELS,
        source_id: str = "myoreach-replay",
        unit: str = "volts",
    ) -> None:
        pylsl = _pylsl()
        info = pylsl.StreamInfo(name, "EMG", n_channels, fs, pylsl.cf_float32, source_id)
        channels = info.desc().append_child("channels")
        for k in range(n_channels):
            channel = channels.append_child("channel")
            channel.append_child_value("label", f"ch{k + 1}")
            channel.append_child_value("unit", unit)
            channel.append_child_value("type", "EMG")
        self.fs = fs
        self.n_channels = n_channels
        self._outlet = pylsl.StreamOutlet(info, chunk_size=0, max_buffered=60)

    def wait_for_consumers(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for an inlet to connect; whether one did."""
        return bool(self._outlet.wait_for_consumers(timeout))

    def push(self, samples: np.ndarray) -> None:
        """Push ``(n_samples, n_channels)`` samples [V], stamped with LSL's clock."""
        arr = validate_chunk(samples, self.fs, expected_fs=self.fs, n_channels=self.n_channels)
        self._outlet.push_chunk(arr)

    def close(self) -> None:
        """Destroy the outlet (inlets see the stream as lost)."""
        del self._outlet


def publish_recording(
    outlet: LslOutlet,
    rec: Recording,
    *,
    chunk_size: int = 100,
    realtime: bool = True,
    on_chunk: Callable[[int], None] | None = None,
) -> int:
    """Push a whole recording through ``outlet``; return the number of samples pushed.

    Args:
        outlet: an open outlet of the recording's rate and channel count.
        rec: the recording.
        chunk_size: samples per push.
        realtime: pace pushes to the recording's rate (else as fast as possible).
        on_chunk: called with the number of samples of each push (progress).
    """
    emg = validate_chunk(rec.emg, rec.fs, expected_fs=outlet.fs, n_channels=outlet.n_channels)
    t0 = time.monotonic()
    for start in range(0, emg.shape[0], chunk_size):
        block = emg[start : start + chunk_size]
        if realtime:
            delay = t0 + (start + block.shape[0]) / rec.fs - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        outlet.push(block)
        if on_chunk is not None:
            on_chunk(block.shape[0])
    return int(emg.shape[0])


class LslSource:
    """:class:`~myoreach.live.emg_source.EmgSource` reading an LSL EMG stream, in volts.

    The stream is resolved, its description read and checked (:func:`check_stream`:
    channel count, rate, format, unit) before the inlet opens; its samples are scaled from
    the stream's unit to volts.

    Args:
        stream_name: LSL stream name to resolve.
        resolve_timeout: how long to look for the stream and to read its description [s].
        expected_fs: rate the pipeline runs at [Hz].
        n_channels: channel count the pipeline expects.
        unit: the unit the operator states, for a stream that declares none
            (see :func:`check_stream`).

    Raises:
        LslError: no stream of that name found in time, or it vanished while being opened.
        ChunkError: the stream's channel count, rate, format or unit does not fit the
            pipeline (the message says what to change).
    """

    name = "lsl"

    def __init__(
        self,
        stream_name: str = DEFAULT_STREAM_NAME,
        *,
        resolve_timeout: float = 5.0,
        expected_fs: float = EMG_FS,
        n_channels: int = N_CHANNELS,
        unit: str | None = None,
    ) -> None:
        pylsl = _pylsl()
        inlet, full = _open_inlet(pylsl, stream_name, resolve_timeout)
        check = check_stream(full, unit=unit, expected_fs=expected_fs, n_channels=n_channels)
        if not check.usable:
            del inlet
            raise ChunkError(check.reason)
        self.check = check
        self.stream_name = stream_name
        self.fs = check.fs
        self.n_channels = n_channels
        self.scale = check.scale
        """Volts per stream unit [V]."""
        self._lost_error = pylsl.util.LostError
        self._inlet = inlet
        try:
            self._inlet.open_stream(timeout=resolve_timeout)
        except (pylsl.util.TimeoutError, pylsl.util.LostError) as exc:
            raise LslError(f"LSL stream {stream_name!r} could not be opened: {exc}") from exc
        self._next = 0
        self._exhausted = False

    @property
    def samples_read(self) -> int:
        """Samples read from the stream so far (the next chunk's ``first_index``)."""
        return self._next

    @property
    def exhausted(self) -> bool:
        """The outlet is gone and every sample it sent was read."""
        return self._exhausted

    def read(self, max_samples: int, timeout: float) -> SampleChunk | None:
        """Next chunk (waits up to ``timeout`` [s] for the first sample), ``None`` if none.

        Raises:
            ChunkError: the chunk has NaN/inf samples (it is dropped; the stream goes on).
        """
        if self._exhausted:
            return None
        try:
            samples, stamps = self._inlet.pull_chunk(
                timeout=timeout, max_samples=max_samples, min_samples=1
            )
        except self._lost_error:
            self._exhausted = True
            return None
        if samples is None or len(stamps) == 0:
            return None
        first = self._next
        self._next += len(stamps)
        if self.scale != 1.0:
            samples = np.asarray(samples, dtype=np.float64) * self.scale
        arr = validate_chunk(samples, self.fs, expected_fs=self.fs, n_channels=self.n_channels)
        return SampleChunk(arr, self.fs, first, float(stamps[0]))

    def close(self) -> None:
        """Close the inlet."""
        self._inlet.close_stream()


def _open_inlet(pylsl: Any, stream_name: str, timeout: float) -> tuple[Any, Any]:
    """Resolve ``stream_name`` and read its full description: (inlet, full stream info).

    Raises:
        LslError: not found within ``timeout`` [s], or lost before its description came.
    """
    found = pylsl.resolve_byprop("name", stream_name, 1, timeout)
    if not found:
        raise LslError(f"no LSL stream named {stream_name!r} found in {timeout:g} s")
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, recover=False, as_numpy=True)
    try:
        full = inlet.info(timeout=timeout)
    except (pylsl.util.TimeoutError, pylsl.util.LostError) as exc:
        raise LslError(f"LSL stream {stream_name!r}: its description did not come: {exc}") from exc
    return inlet, full


def inspect_stream(
    stream_name: str,
    *,
    timeout: float = 5.0,
    unit: str | None = None,
    expected_fs: float = EMG_FS,
    n_channels: int = N_CHANNELS,
) -> StreamCheck:
    """Resolve ``stream_name`` and check it (:func:`check_stream`) without reading samples.

    Args:
        stream_name: LSL stream name.
        timeout: how long to look for it and to read its description [s].
        unit: the unit the operator states (for a stream that declares none).
        expected_fs: rate the pipeline runs at [Hz].
        n_channels: channel count the pipeline expects.

    Raises:
        LslError: not found in time.
        LslUnitError: ``unit`` is not an accepted unit.
    """
    pylsl = _pylsl()
    inlet, full = _open_inlet(pylsl, stream_name, timeout)
    try:
        return check_stream(full, unit=unit, expected_fs=expected_fs, n_channels=n_channels)
    finally:
        del inlet


def find_streams(
    wait: float = 2.0, *, unit: str | None = None, info_timeout: float = 2.0
) -> list[StreamCheck]:
    """Every LSL stream this process can see, checked (:func:`check_stream`), by name.

    Args:
        wait: how long to listen for streams [s].
        unit: the unit the operator would state (for streams that declare none).
        info_timeout: how long to wait for each stream's description [s].
    """
    pylsl = _pylsl()
    checks = []
    for info in pylsl.resolve_streams(wait):
        inlet = pylsl.StreamInlet(info, max_buflen=1, recover=False)
        try:
            full = inlet.info(timeout=info_timeout)
        except (pylsl.util.TimeoutError, pylsl.util.LostError) as exc:
            check = check_stream(info, unit=unit)  # no description: no unit either
            check = StreamCheck(**{**asdict(check), "problems": (
                *check.problems, f"its description could not be read ({exc})")})  # fmt: skip
        else:
            check = check_stream(full, unit=unit)
        finally:
            del inlet
        checks.append(check)
    return sorted(checks, key=lambda c: (c.name, c.source_id))
