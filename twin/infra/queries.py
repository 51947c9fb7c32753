"""Asking over Zenoh: a query's replies and the liveliness tokens that match a key expression.

:func:`query` sends one query and returns its replies as :class:`Answer` values (the key and
payload of a good reply, or the error text of a failed one), so no caller handles Zenoh's
reply objects; :func:`tokens` lists the keys of the liveliness tokens that match.
"""

from __future__ import annotations

from typing import NamedTuple

import zenoh

from twin.infra.session import zenoh_error_text

__all__ = ["Answer", "QueryError", "query", "tokens"]


class QueryError(RuntimeError):
    """The query could not be sent (a closed session, an invalid key expression)."""


class Answer(NamedTuple):
    """One reply: ``key`` and ``payload`` of a good reply, or ``error`` (its text) of a failed one."""

    key: str
    payload: bytes | None
    error: str | None

    @property
    def ok(self) -> bool:
        return self.error is None


def query(session: zenoh.Session, key: str, payload: bytes | None = None, timeout: float = 5.0) -> list[Answer]:
    """Every reply to a query on ``key`` within ``timeout`` seconds (possibly none)."""
    try:
        replies = list(session.get(key, payload=payload, timeout=timeout))
    except Exception as exc:  # a closed session, an invalid key
        raise QueryError(f"query on {key} failed: {zenoh_error_text(exc)}") from None
    out = []
    for reply in replies:
        if reply.ok is not None:
            out.append(Answer(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), None))
        else:
            err = reply.err
            out.append(Answer(key, None, err.payload.to_string() if err is not None else "unknown error"))
    return out


def tokens(session: zenoh.Session, key: str, timeout: float = 2.0) -> list[str]:
    """The keys of the liveliness tokens matching ``key`` that answer within ``timeout`` seconds."""
    try:
        replies = list(session.liveliness().get(key, timeout=timeout))
    except Exception as exc:
        raise QueryError(f"liveliness query on {key} failed: {zenoh_error_text(exc)}") from None
    return [str(r.ok.key_expr) for r in replies if r.ok is not None]
