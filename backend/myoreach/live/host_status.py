"""What the host tells the station about the models of the running session.

The host publishes a ``session_event`` of kind :data:`HOST_STATUS_KIND` whose ``detail`` is
one JSON-encoded :class:`HostStatus`: ``loading`` when a ``session_start`` names a patient
(the host emits no intents until the patient's models are loaded), ``ready`` with the model
serving each region, or ``error`` with the reason (no trained model, a model that does not
fit the stream); after an error the host emits no intents for that session (the robot
rests). The station recorder stores these events with the session.
"""

from __future__ import annotations

from typing import Final, Literal

import msgspec

#: ``kind`` of the session events carrying a :class:`HostStatus`.
HOST_STATUS_KIND: Final[str] = "host_status"

HostState = Literal["loading", "ready", "error"]


class HostStatus(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The host's models for one session.

    Attributes:
        state: ``loading``, ``ready`` (intents flow) or ``error`` (no intents: rest).
        patient_id: the session's patient (``None``: the session named none).
        message: one human-readable line for the clinician.
        models: region (``L``, ``M``, ``R``) → id of the registered model serving it.
        notes: how each region's model was chosen (own, all-region, nearest region).
    """

    state: HostState
    patient_id: int | None
    message: str
    models: dict[str, int] = msgspec.field(default_factory=dict)
    notes: list[str] = msgspec.field(default_factory=list)


_encoder = msgspec.json.Encoder()
_decoder = msgspec.json.Decoder(HostStatus)


def encode_status(status: HostStatus) -> str:
    """The ``detail`` string of a host-status event."""
    return _encoder.encode(status).decode()


def decode_status(detail: str) -> HostStatus | None:
    """The status in a host-status event's ``detail``; ``None`` if it is not a valid one."""
    try:
        return _decoder.decode(detail)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
