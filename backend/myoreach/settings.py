"""Process settings: one validated pydantic-settings object per process, env prefix ``MYOREACH_``.

Each process builds its settings once at start-up (``Settings()``) and passes the object down;
nothing else reads ``os.environ``. Process-specific settings subclass :class:`Settings`.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Settings shared by every MyoReach process.

    Attributes:
        data_dir: Directory for the SQLite database, model artifacts and recordings.
        database_url: SQLAlchemy URL; defaults to ``sqlite:///<data_dir>/myoreach.db``.
        mains_hz: Power-line frequency of the site [Hz] (50 in Europe/Asia, 60 in the Americas).
    """

    model_config = SettingsConfigDict(env_prefix="MYOREACH_", extra="ignore")

    data_dir: Path = Field(default=Path("data"))
    database_url: str = ""
    mains_hz: float = Field(default=50.0, gt=0.0)

    @model_validator(mode="after")
    def _default_database_url(self) -> Settings:
        self.data_dir = self.data_dir.expanduser().resolve()
        if not self.database_url:
            self.database_url = f"sqlite:///{self.data_dir / 'myoreach.db'}"
        return self

    def ensure_data_dir(self) -> Path:
        """Create the data directory if needed, make it owner-only (0700, its files 0600,
        this process's umask 077: :mod:`myoreach.private_files`) and return it."""
        from myoreach.private_files import make_private

        make_private(self.data_dir)
        return self.data_dir
