"""How people get into a station's listeners: log-in limits, password cost, tokens and the
Host names a listener answers. The REST API (:class:`myoreach.api.settings.ApiSettings`) and
the dashboard (``DashboardSettings``) both extend these, so a clinician's log-in follows one
policy wherever they log in.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from pydantic import Field, SecretStr, field_validator

from myoreach.services.login import LoginPolicy
from myoreach.services.passwords import Passwords
from myoreach.settings import Settings

JWT_SECRET_FILE = "jwt_secret"

#: Shortest signing key accepted [bytes] (HS256 wants a key as long as its hash, 32 bytes).
MIN_JWT_SECRET_BYTES = 32


class AccessSettings(Settings):
    """Access settings (env ``MYOREACH_JWT_SECRET``, ``MYOREACH_LOGIN_FREE_FAILURES``, ...).

    Attributes:
        jwt_secret: HS256 signing key; when unset, one is generated once and stored in
            ``data_dir/jwt_secret`` (file mode 0600).
        token_lifetime_s: Lifetime of an access token [s] (default 15 min).
        allowed_hosts: Host header values a listener answers (the loopback names by default,
            plus its bind address when that is a specific address): a page of another site
            that resolves its own name to 127.0.0.1 (DNS rebinding) is refused with 400.
            ``["*"]`` turns the check off (behind a proxy that checks it).
        login_free_failures: Failed log-ins of one account before it is locked out.
        login_client_free_failures: Failed log-ins from one client before it is locked out.
        login_lockout_base_s: First lock-out after the free failures [s]; doubles per failure.
        login_lockout_max_s: Longest lock-out [s].
        login_client_in_flight: Log-in checks one client may have running at once.
        login_max_hashes: Password checks running at once (each holds the argon2 memory).
            See :mod:`myoreach.services.login`.
        argon2_time_cost, argon2_memory_kib, argon2_parallelism: Cost of new password hashes
            (argon2-cffi's recommended defaults; the unknown-user dummy check uses the same).
    """

    jwt_secret: SecretStr | None = None
    token_lifetime_s: float = Field(default=900.0, gt=0.0)
    allowed_hosts: list[str] = Field(default_factory=lambda: ["127.0.0.1", "localhost"])
    login_free_failures: int = Field(default=5, ge=0, le=1000)
    login_client_free_failures: int = Field(default=20, ge=0, le=100_000)
    login_lockout_base_s: float = Field(default=1.0, ge=0.0, le=86_400.0, allow_inf_nan=False)
    login_lockout_max_s: float = Field(default=300.0, ge=0.0, le=86_400.0, allow_inf_nan=False)
    login_client_in_flight: int = Field(default=2, ge=1, le=64)
    login_max_hashes: int = Field(default=4, ge=1, le=64)
    argon2_time_cost: int = Field(default=3, ge=1)
    argon2_memory_kib: int = Field(default=65536, ge=8)
    argon2_parallelism: int = Field(default=4, ge=1)

    def login_policy(self) -> LoginPolicy:
        """The log-in limits of these settings."""
        return LoginPolicy(
            free_failures=self.login_free_failures,
            client_free_failures=self.login_client_free_failures,
            base_s=self.login_lockout_base_s,
            max_s=self.login_lockout_max_s,
            client_in_flight=self.login_client_in_flight,
            max_hashes=self.login_max_hashes,
        )

    def passwords(self) -> Passwords:
        """The password hasher with the cost of these settings."""
        return Passwords(self.argon2_time_cost, self.argon2_memory_kib, self.argon2_parallelism)

    @field_validator("jwt_secret")
    @classmethod
    def _long_enough(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None and 0 < len(v.get_secret_value().encode()) < MIN_JWT_SECRET_BYTES:
            raise ValueError(
                f"the JWT secret must be at least {MIN_JWT_SECRET_BYTES} bytes (a short key "
                "can be guessed offline from any token); leave it unset to have one generated"
            )
        return v


def resolve_jwt_secret(settings: AccessSettings) -> str:
    """The JWT signing key: the configured one, else the one stored in ``data_dir``.

    A missing key file is created with mode 0600 (owner read/write only) holding 64 random
    bytes (URL-safe base64); an existing one is reused so tokens survive a restart.
    """
    if settings.jwt_secret is not None and settings.jwt_secret.get_secret_value():
        return settings.jwt_secret.get_secret_value()
    path: Path = settings.ensure_data_dir() / JWT_SECRET_FILE
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        secret = path.read_text().strip()
        if len(secret.encode()) < MIN_JWT_SECRET_BYTES:
            raise ValueError(
                f"JWT secret file {path} holds fewer than {MIN_JWT_SECRET_BYTES} bytes; "
                "delete it to regenerate"
            ) from None
        return secret
    secret = secrets.token_urlsafe(64)
    with os.fdopen(fd, "w") as fh:
        fh.write(secret)
    return secret
