"""Session exports (CSV, JSON, EDF+) streamed from the database in bounded memory, each
allowed (or refused) and audited by :func:`~myoreach.services.export.access.authorize_export`."""

from myoreach.services.export.access import authorize_export
from myoreach.services.export.csv_export import csv_header, iter_session_csv
from myoreach.services.export.edf_export import (
    ExportError,
    edf_label,
    edf_temp_file,
    iter_file_and_delete,
    write_session_edf,
)
from myoreach.services.export.json_export import iter_session_json

__all__ = [
    "ExportError",
    "authorize_export",
    "csv_header",
    "edf_label",
    "edf_temp_file",
    "iter_file_and_delete",
    "iter_session_csv",
    "iter_session_json",
    "write_session_edf",
]
