"""A model refuses a live stream that does not match what it was trained on."""

from __future__ import annotations

import pytest

from myoreach_models.stream_spec import StreamMismatchError, StreamSpec

SPEC = StreamSpec(
    channel_names=("a", "b", "c"),
    fs=2000.0,
    window=450,
    increment=50,
    classes=(0, 1, 2),
    preprocessing={"notch_hz": 50.0, "signal": "filtered"},
)


def test_matching_stream_passes_and_round_trips():
    SPEC.check(
        channel_names=["a", "b", "c"],
        fs=2000.0,
        window=450,
        increment=50,
        preprocessing={"notch_hz": 50.0, "signal": "filtered"},
    )
    assert StreamSpec.from_dict(SPEC.to_dict()) == SPEC


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"channel_names": ["a", "b"]}, "channels"),
        ({"channel_names": ["a", "c", "b"]}, "channels"),
        ({"fs": 1000.0}, "sampling rate"),
        ({"window": 200}, "window"),
        ({"increment": 25}, "increment"),
        ({"preprocessing": {"notch_hz": 60.0, "signal": "filtered"}}, "preprocessing"),
    ],
)
def test_mismatch_is_refused(kwargs, word):
    with pytest.raises(StreamMismatchError, match=word):
        SPEC.check(**kwargs)
