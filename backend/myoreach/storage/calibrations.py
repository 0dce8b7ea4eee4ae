"""A patient's current MVC calibration: the newest ``calibrations`` row over the stream's
11 channels (the dashboard's %MVC display and the host's MVC-normalised models read it)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.channels import CHANNEL_NAMES
from myoreach.storage.assets import Calibration


@dataclass(frozen=True)
class CurrentMvc:
    """A patient's current MVC calibration.

    Attributes:
        id: its ``calibrations`` row.
        mvc: (11,) MVC of each channel [V], order of ``CHANNEL_NAMES``.
        created_at: when it was stored (UTC).
        estimated: the channels whose MVC was estimated, not measured (skipped muscles).
    """

    id: int
    mvc: NDArray[np.float64]
    created_at: datetime
    estimated: tuple[str, ...] = ()


def current_mvc(factory: sessionmaker[Session], patient_id: int) -> CurrentMvc | None:
    """The patient's newest calibration whose channels are ``CHANNEL_NAMES`` (a calibration
    of another electrode set is passed over), or None."""
    with factory() as db:
        rows = db.scalars(
            select(Calibration)
            .where(Calibration.patient_id == patient_id)
            .order_by(Calibration.created_at.desc(), Calibration.id.desc())
        )
        for row in rows:
            if tuple(row.channel_names) == CHANNEL_NAMES:
                mvc = np.asarray(row.mvc, np.float64)
                return CurrentMvc(int(row.id), mvc, row.created_at, tuple(row.estimated_channels))
    return None
