"""Password hashing (argon2) and participant link tokens."""

from __future__ import annotations

import functools
import secrets

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

_hasher = PasswordHasher()

#: bytes of randomness in a participant token: 24 bytes = 192 bits (>= 128 required).
TOKEN_BYTES = 24


def hash_password(password: str) -> str:
    """An argon2id hash of ``password`` for storage."""
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    """Whether ``password`` matches the stored argon2 hash."""
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


@functools.cache
def dummy_hash() -> str:
    """A hash no password is known for: an unknown username is checked against it."""
    return _hasher.hash(secrets.token_urlsafe(16))


def new_token() -> str:
    """An unguessable participant link token (URL-safe, 192 random bits)."""
    return secrets.token_urlsafe(TOKEN_BYTES)
