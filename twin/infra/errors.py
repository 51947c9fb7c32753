"""What the Zenoh layer raises: one line each, naming what is wrong."""

from __future__ import annotations

__all__ = ["SecurityError", "SessionError", "UnreachableError"]


class SessionError(RuntimeError):
    """A Zenoh session could not be opened (bad config file, endpoint in use or malformed)."""


class UnreachableError(SessionError):
    """A Zenoh client found nothing answering at the endpoints it connects to."""


class SecurityError(SessionError):
    """A certificate folder or file of the secure profile that cannot be used, naming the file."""
