"""Password hashing (argon2id): the one hasher of the API, the dashboard and the CLI."""

from __future__ import annotations

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError


class Passwords:
    """Argon2id password hashing with a given cost.

    Args:
        time_cost: Argon2 iterations.
        memory_kib: Argon2 memory [KiB].
        parallelism: Argon2 lanes.

    Verification reads the cost from each stored hash, so the cost can change over time.
    """

    def __init__(self, time_cost: int = 3, memory_kib: int = 65536, parallelism: int = 4) -> None:
        self._hasher = PasswordHasher(
            time_cost=time_cost, memory_cost=memory_kib, parallelism=parallelism
        )
        # Verified against when the username is unknown, so both cases cost the same time.
        self._dummy = self._hasher.hash("myoreach-dummy-password")

    def hash(self, password: str) -> str:
        """Salted argon2id hash of ``password``."""
        return self._hasher.hash(password)

    def verify(self, password_hash: str | None, password: str) -> bool:
        """True if ``password`` matches ``password_hash``. ``None`` (unknown user) still
        spends the time of one verification and returns False."""
        try:
            ok = self._hasher.verify(password_hash or self._dummy, password)
        except (VerifyMismatchError, VerificationError, InvalidHashError):
            return False
        return ok and password_hash is not None


_default: Passwords | None = None


def default_passwords() -> Passwords:
    """The process-wide :class:`Passwords` with argon2-cffi's recommended cost."""
    global _default
    if _default is None:
        _default = Passwords()
    return _default


def hash_password(password: str) -> str:
    """Argon2id hash of ``password`` at the recommended cost."""
    return default_passwords().hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    """Check ``password`` against ``password_hash`` (see :meth:`Passwords.verify`)."""
    return default_passwords().verify(password_hash, password)
