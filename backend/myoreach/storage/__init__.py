"""Storage: SQLAlchemy 2 models, engine/session helpers, Alembic migrations, EMG chunks."""

from myoreach.storage.assets import Calibration, ClassifierModel, RecordingRow
from myoreach.storage.audit import AuditEntry, AuditLogImmutableError
from myoreach.storage.base import NAMING_CONVENTION, Base, utcnow
from myoreach.storage.db import (
    MIGRATIONS_DIR,
    SQLITE_BUSY_TIMEOUT_MS,
    alembic_config,
    current_revision,
    downgrade_database,
    make_engine,
    make_session_factory,
    upgrade_database,
)
from myoreach.storage.emg_chunks import (
    EmgBlock,
    EmgChunkError,
    decode_chunk,
    encode_chunk,
    iter_emg_chunks,
    make_emg_chunk,
)
from myoreach.storage.people import (
    CONSENT_SCOPES,
    SEXES,
    SIDES,
    USER_ROLES,
    ClinicalScore,
    Consent,
    LoginFailure,
    Patient,
    PatientClinician,
    User,
)
from myoreach.storage.plans import TreatmentPlan
from myoreach.storage.recordings import load_stored_recording, store_recording
from myoreach.storage.registry import activate_classifier, active_classifier
from myoreach.storage.sessions import (
    SESSION_MODES,
    SESSION_STATUSES,
    TRIAL_STATUSES,
    TrainingSession,
    Trial,
    TrialMetrics,
)
from myoreach.storage.timeseries import EmgChunk, IntentRow, RobotSample, SessionEvent

__all__ = [
    "CONSENT_SCOPES",
    "MIGRATIONS_DIR",
    "NAMING_CONVENTION",
    "SESSION_MODES",
    "SESSION_STATUSES",
    "SEXES",
    "SIDES",
    "SQLITE_BUSY_TIMEOUT_MS",
    "TRIAL_STATUSES",
    "USER_ROLES",
    "AuditEntry",
    "AuditLogImmutableError",
    "Base",
    "Calibration",
    "ClassifierModel",
    "ClinicalScore",
    "Consent",
    "EmgBlock",
    "EmgChunk",
    "EmgChunkError",
    "IntentRow",
    "LoginFailure",
    "Patient",
    "PatientClinician",
    "RecordingRow",
    "RobotSample",
    "SessionEvent",
    "TrainingSession",
    "TreatmentPlan",
    "Trial",
    "TrialMetrics",
    "User",
    "activate_classifier",
    "active_classifier",
    "alembic_config",
    "current_revision",
    "decode_chunk",
    "downgrade_database",
    "encode_chunk",
    "iter_emg_chunks",
    "load_stored_recording",
    "make_emg_chunk",
    "make_engine",
    "make_session_factory",
    "store_recording",
    "upgrade_database",
    "utcnow",
]
