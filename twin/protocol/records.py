"""Records that only recordings hold: a command with the reply it got."""

from __future__ import annotations

from typing import Annotated, Any

from msgspec import Meta, Struct

from twin.protocol.replies import Reply

__all__ = ["CommandRecord"]


class CommandRecord(Struct, frozen=True, forbid_unknown_fields=True, omit_defaults=True):
    """A command sent to ``omnitwin/<id>/cmd/<verb>`` and the reply it got (channel of that key)."""

    verb: Annotated[str, Meta(max_length=256, description="the command's verb")]
    request: Annotated[Any, Meta(description="the request's JSON payload (null for none), or "
                                             "{\"unparsed\": text} for what was not JSON")]
    reply: Reply
    t: Annotated[float, Meta(ge=0, description="simulated time when the reply was made [s]; left out when the "
                                               "command was refused before reaching the loop")] | None = None
