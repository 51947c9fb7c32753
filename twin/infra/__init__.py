"""The one Zenoh layer: sessions, declarations, queries and replies, for every omnitwin process.

- :mod:`twin.infra.session`: opening a session the twin's way (explicit endpoints, scouting
  off, loopback by default, retries for a client), and Zenoh's errors in one line;
- :mod:`twin.infra.declarations`: publishers, subscribers, queryables and tokens declared
  together and undeclared together;
- :mod:`twin.infra.queries`: a query's replies and the liveliness tokens that match;
- :mod:`twin.infra.replies`: answering queries, at once or from a pool when the answer is a
  future that may be withdrawn at its deadline;
- :mod:`twin.infra.latest`: the newest message of a subscription, to wait on;
- :mod:`twin.infra.security`: the secure profile (certificates per role, TLS with mutual
  authentication, access rules over the key space).

It knows Zenoh and the twin's key space, and nothing of the twin's messages:
:mod:`twin.protocol` says what the bytes mean.
"""

from twin.infra.declarations import Declarations
from twin.infra.errors import SecurityError, SessionError, UnreachableError
from twin.infra.latest import Recent
from twin.infra.queries import Answer, QueryError, query, tokens
from twin.infra.replies import Pending, ReplyPool, reply
from twin.infra.security import SECURE_ENDPOINT, Identity, load_identity
from twin.infra.session import (
    DEFAULT_ENDPOINT,
    EPHEMERAL_ENDPOINT,
    check_endpoint,
    make_config,
    open_session,
    zenoh_error_text,
)

__all__ = [
    "DEFAULT_ENDPOINT",
    "EPHEMERAL_ENDPOINT",
    "SECURE_ENDPOINT",
    "Answer",
    "Declarations",
    "Identity",
    "Pending",
    "QueryError",
    "Recent",
    "ReplyPool",
    "SecurityError",
    "SessionError",
    "UnreachableError",
    "check_endpoint",
    "load_identity",
    "make_config",
    "open_session",
    "query",
    "reply",
    "tokens",
    "zenoh_error_text",
]
