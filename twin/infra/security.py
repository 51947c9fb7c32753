"""The secure profile: who may do what on the twin's Zenoh network.

A certificate authority of the deployment's own signs one certificate per *role*; every link is
TLS with mutual authentication (both ends show a certificate signed by that CA), and the
server's session (or a router between, which carries the same rules) applies Zenoh's access
control by the common name of the remote's certificate, with ``default_permission: deny``.

Roles (a certificate's common name is its role):

- ``observer``: subscribe to states (``omnitwin/<id>/state``, ``omnitwin/@fleet/<name>/state``)
  and online estimates (``omnitwin/<id>/estimate``),
  watch liveliness tokens, query ``info``; nothing else;
- ``operator``: what an observer may, and query ``cmd/**`` (drive the twin);
- ``bridge-<id>``: for robot ``<id>`` only: subscribe to its ``state`` and ``hw/dac``, put its
  ``hw/counts`` and ``plant/torque``, declare its ``bridge/alive`` token, query its ``info``;
- ``controller-<id>``: an external controller of robot ``<id>`` in hardware mode: subscribe to
  its ``state`` and ``hw/counts``, put its ``hw/dac``, query its ``info``;
- ``server``: everything under ``omnitwin/**``: the only role that may publish states, serve
  commands and info, and declare ``alive`` tokens (a twin server, or a replay);
- ``router``: a Zenoh router between the others; trusted like a server by the server it links to,
  and it applies these same rules to the sessions linked to it.

So a session that is not the server cannot forge a state, answer a query, declare a ghost robot
or inject board traffic, and a bridge cannot touch another robot. :data:`GRANTS` is the one
table the rules are generated from; docs/security.md explains them.

Files, in one folder (``omnitwin secure init``): ``ca.pem`` and ``ca-key.pem`` (keep the key
offline in production), and per role ``<role>.pem`` and ``<role>-key.pem`` (mode 0600).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import stat
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin import protocol
from twin.infra.errors import SecurityError

__all__ = [
    "CLIENT_ROLES",
    "DEFAULT_HOSTS",
    "FIXED_ROLES",
    "GRANTS",
    "SECURE_ENDPOINT",
    "Grant",
    "Identity",
    "SecurityError",
    "access_control",
    "check_role",
    "dumps",
    "grants",
    "init",
    "issue",
    "load_identity",
    "roles_in",
    "rules_markdown",
    "served_roles",
    "tls_settings",
    "zenoh_config",
]

SECURE_ENDPOINT = "tls/127.0.0.1:7447"
"""Where ``omnitwin serve --secure`` listens unless told otherwise: TLS, this machine only."""
FIXED_ROLES = ("server", "router", "operator", "observer")
"""The roles every deployment has; a robot adds ``bridge-<id>`` and ``controller-<id>``."""
CLIENT_ROLES = ("operator", "observer")
DEFAULT_HOSTS = ("localhost", "127.0.0.1", "::1")
"""The names a server's and a router's certificate are valid for unless told others."""
CERTIFICATE_DAYS = 365
CA_DAYS = 3650
_PER_ROBOT = re.compile(r"(bridge|controller)-(.+)")


def check_role(role: str) -> str:
    """``role`` if it is a role name: one of :data:`FIXED_ROLES`, ``bridge-<id>`` or ``controller-<id>``."""
    m = _PER_ROBOT.fullmatch(role) if isinstance(role, str) else None
    if role in FIXED_ROLES or (m is not None and _valid_id(m[2])):
        return role
    raise SecurityError(f"unknown role {role!r}: use {', '.join(FIXED_ROLES)}, bridge-<robot id> or "
                        "controller-<robot id>")


def _valid_id(robot_id: str) -> bool:
    try:
        protocol.check_robot_id(robot_id)
    except protocol.ProtocolError:
        return False
    return True


# -- the rules ---------------------------------------------------------------------------------

_ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                 "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")
_ACTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # action: (messages the remote may send us, messages we may send it)
    "subscribe": (("declare_subscriber",), ("put", "delete")),
    "publish": (("put", "delete"), ("declare_subscriber",)),
    "query": (("query",), ("reply", "declare_queryable")),
    "token": (("liveliness_token",), ()),
    "watch": (("liveliness_query", "declare_liveliness_subscriber"), ("liveliness_token", "reply")),
    "all": (_ALL_MESSAGES, _ALL_MESSAGES),
}


@dataclass(frozen=True)
class Grant:
    """What a remote with some role may do on ``keys`` (Zenoh key expressions): ``action`` is
    ``subscribe``, ``publish``, ``query``, ``token`` (declare liveliness tokens), ``watch``
    (query and subscribe to liveliness tokens) or ``all``. Each becomes the Zenoh rules for
    both directions: a subscription lets the data flow out to it, a query its replies."""

    action: str
    keys: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.action not in _ACTIONS:
            raise ValueError(f"unknown action {self.action!r}: one of {', '.join(_ACTIONS)}")


_OBSERVE = (Grant("subscribe", (protocol.STATE_ALL, protocol.FLEET_STATE_ALL, protocol.ESTIMATE_ALL)),
            Grant("query", (protocol.INFO_ALL,)),
            Grant("watch", (f"{protocol.PREFIX}/**",)))
GRANTS: dict[str, tuple[Grant, ...]] = {
    "observer": _OBSERVE,
    "operator": (*_OBSERVE, Grant("query", (protocol.CMD_ALL,))),
    "server": (Grant("all", (f"{protocol.PREFIX}/**",)),),
    "router": (Grant("all", (f"{protocol.PREFIX}/**",)),),
}
"""The grants of the fixed roles; :func:`grants` adds the per-robot ones."""


def grants(role: str) -> tuple[Grant, ...]:
    """What ``role`` may do (see the module docstring)."""
    check_role(role)
    if role in GRANTS:
        return GRANTS[role]
    kind, rid = _PER_ROBOT.fullmatch(role).groups()  # type: ignore[union-attr]
    own = (Grant("query", (protocol.info_key(rid),)), Grant("watch", (f"{protocol.PREFIX}/{rid}/**",)))
    if kind == "bridge":
        return (Grant("subscribe", (protocol.state_key(rid), protocol.dac_key(rid))),
                Grant("publish", (protocol.counts_key(rid), protocol.torque_key(rid))),
                Grant("token", (protocol.bridge_alive_key(rid),)), *own)
    return (Grant("subscribe", (protocol.state_key(rid), protocol.counts_key(rid))),
            Grant("publish", (protocol.dac_key(rid),)), *own)


_SAYS = {"subscribe": "subscribe (receive the puts)", "publish": "put", "query": "query (receive the replies)",
         "token": "declare liveliness tokens", "watch": "see liveliness tokens (subscribe, query)",
         "all": "everything (put, subscribe, query, reply, serve queries, tokens)"}


def rules_markdown() -> str:
    """The rules as a Markdown table, one row per grant (per-robot roles shown for ``<id>``):
    what docs/security.md shows, generated from :data:`GRANTS` and :func:`grants`."""
    rows = ["| role | may | on keys |", "|---|---|---|"]
    for role in (*FIXED_ROLES, "bridge-robot0", "controller-robot0"):
        for grant in grants(role):
            keys = ", ".join(f"`{k.replace('/robot0/', '/<id>/')}`" for k in grant.keys)
            rows.append(f"| `{role.replace('-robot0', '-<id>')}` | {_SAYS[grant.action]} | {keys} |")
    return "\n".join(rows) + "\n"


def access_control(roles: Iterable[str]) -> dict[str, Any]:
    """Zenoh's ``access_control`` section for the server (or a router) giving each of ``roles``
    its :func:`grants`, everything else denied."""
    rules, subjects, policies = [], [], []
    for role in sorted(set(roles)):
        names = []
        for k, grant in enumerate(grants(role)):
            inbound, outbound = _ACTIONS[grant.action]
            for flow, messages in (("ingress", inbound), ("egress", outbound)):
                if messages:
                    names.append(f"{role}/{k}/{flow}")
                    rules.append({"id": names[-1], "permission": "allow", "flows": [flow],
                                  "messages": list(messages), "key_exprs": list(grant.keys)})
        subjects.append({"id": role, "cert_common_names": [role]})
        policies.append({"id": role, "rules": names, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


# -- certificates -----------------------------------------------------------------------------


def init(directory: str | Path, robots: Sequence[str] = ("robot0",), hosts: Sequence[str] = DEFAULT_HOSTS,
         days: int = CERTIFICATE_DAYS, force: bool = False) -> list[Path]:
    """Create a certificate authority and a certificate per role in ``directory``: the
    :data:`FIXED_ROLES`, and ``bridge-<id>`` and ``controller-<id>`` for each of ``robots``.

    The server's and the router's certificates are valid for ``hosts`` (names and IP
    addresses the others connect to them by); every certificate for ``days`` days (the CA for
    ten years). Keys are ECDSA P-256, written with mode 0600. Refuses to overwrite an existing
    CA unless ``force``; with it, every role that has a certificate in ``directory`` is issued
    again with the new CA as well, so none is left signed by the old one. Returns the files written.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    folder = Path(directory)
    roles = _roles_of(robots)
    _check_days(days)
    if (folder / "ca.pem").exists() and not force:
        raise SecurityError(f"{folder / 'ca.pem'} exists: a new CA would make every certificate signed by it "
                            "useless; pass --force to replace it")
    if (folder / "ca.pem").exists():  # replacing the CA: every role already here is issued again too
        roles += [r for r in roles_in(folder) if r not in roles]
    folder.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_ca_name()).issuer_name(_ca_name()).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=CA_DAYS))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
          .sign(ca_key, hashes.SHA256()))
    written = [_write_pem(folder / "ca.pem", ca), _write_key(folder / "ca-key.pem", ca_key)]
    return written + _sign_roles(folder, ca, ca_key, roles, hosts, days)


def issue(directory: str | Path, roles: Sequence[str], hosts: Sequence[str] = DEFAULT_HOSTS,
          days: int = CERTIFICATE_DAYS) -> list[Path]:
    """(Re)issue the certificate and a new key of each of ``roles`` with the CA of ``directory``
    (its ``ca-key.pem`` must be there): rotation without a new CA, or a new robot's roles.
    The other certificates stay valid. Returns the files written."""
    from cryptography.hazmat.primitives import serialization

    folder = Path(directory)
    for role in roles:
        check_role(role)
    _check_days(days)
    ca = _read_certificate(folder / "ca.pem")
    try:
        ca_key = serialization.load_pem_private_key(_read(folder / "ca-key.pem"), password=None)
    except ValueError:
        raise SecurityError(f"{folder / 'ca-key.pem'}: not a PEM private key") from None
    if ca_key.public_key() != ca.public_key():
        raise SecurityError(f"{folder / 'ca-key.pem'}: not the key of {folder / 'ca.pem'}")
    return _sign_roles(folder, ca, ca_key, list(roles), hosts, days)


def _roles_of(robots: Sequence[str]) -> list[str]:
    for rid in robots:
        protocol.check_robot_id(rid)
    return [*FIXED_ROLES, *(f"{kind}-{rid}" for rid in robots for kind in ("bridge", "controller"))]


def _check_days(days: int) -> None:
    if not 1 <= days <= CA_DAYS:
        raise SecurityError(f"days: must be between 1 and {CA_DAYS}, got {days}")


def _ca_name() -> Any:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "omnitwin"),
                      x509.NameAttribute(NameOID.COMMON_NAME, "omnitwin certificate authority")])


def _sign_roles(folder: Path, ca: Any, ca_key: Any, roles: Sequence[str], hosts: Sequence[str],
                days: int) -> list[Path]:
    """A new key and a certificate signed by ``ca`` for each of ``roles``, written in ``folder``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    alt_names = [_alt_name(h) for h in hosts]
    written = []
    for role in roles:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "omnitwin"),
                                            x509.NameAttribute(NameOID.COMMON_NAME, role)]))
                   .issuer_name(ca.subject).public_key(key.public_key()).serial_number(x509.random_serial_number())
                   .not_valid_before(now - datetime.timedelta(minutes=5))
                   .not_valid_after(now + datetime.timedelta(days=days))
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                         ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                   .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                                  critical=False))
        if role in ("server", "router"):  # the ends others connect to, by these names
            builder = builder.add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
        written += [_write_pem(folder / f"{role}.pem", builder.sign(ca_key, hashes.SHA256())),
                    _write_key(folder / f"{role}-key.pem", key)]
    return written


def _alt_name(host: str) -> Any:
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _write_pem(path: Path, certificate: Any) -> Path:
    from cryptography.hazmat.primitives import serialization

    path.write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    return path


def _write_key(path: Path, key: Any) -> Path:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(path, 0o600)  # also when the file was there with another mode
    return path


@dataclass(frozen=True)
class Identity:
    """A role's files in a certificate folder, checked by :func:`load_identity`."""

    directory: Path
    role: str

    @property
    def ca(self) -> Path:
        return self.directory / "ca.pem"

    @property
    def certificate(self) -> Path:
        return self.directory / f"{self.role}.pem"

    @property
    def key(self) -> Path:
        return self.directory / f"{self.role}-key.pem"


def load_identity(directory: str | Path, role: str, now: datetime.datetime | None = None) -> Identity:
    """The identity of ``role`` in ``directory``, after checking what Zenoh would refuse with a
    less helpful message: the CA and the role's certificate and key exist and parse, the
    certificate is the role's (common name), signed by that CA, valid now, and matches the key.
    :class:`SecurityError` naming the file otherwise."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import serialization

    identity = Identity(Path(directory), check_role(role))
    if not identity.directory.is_dir():
        raise SecurityError(f"{identity.directory}: no such certificate folder (make one with: omnitwin secure init "
                            f"{identity.directory})")
    ca = _read_certificate(identity.ca)
    certificate = _read_certificate(identity.certificate)
    names = [a.value for a in certificate.subject.get_attributes_for_oid(x509.oid.NameOID.COMMON_NAME)]
    if names != [role]:
        raise SecurityError(f"{identity.certificate}: the certificate of {names[0] if names else 'no one'!r}, "
                            f"not of role {role!r}")
    try:
        ca.public_key().verify(certificate.signature, certificate.tbs_certificate_bytes,
                               *_signature_arguments(certificate))
        if certificate.issuer != ca.subject:
            raise InvalidSignature
    except (InvalidSignature, TypeError, ValueError):
        raise SecurityError(f"{identity.certificate}: not signed by the certificate authority {identity.ca} "
                            "(a certificate from another CA)") from None
    moment = now or datetime.datetime.now(datetime.UTC)
    for path, cert in ((identity.ca, ca), (identity.certificate, certificate)):
        if moment < cert.not_valid_before_utc:
            raise SecurityError(f"{path}: not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC")
        if moment > cert.not_valid_after_utc:
            raise SecurityError(f"{path}: expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC (renew it: "
                                "omnitwin secure init, docs/security.md)")
    data = _read(identity.key)
    mode = identity.key.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SecurityError(f"{identity.key}: a private key others may read (mode {stat.S_IMODE(mode):04o}): "
                            f"chmod 600 {identity.key}")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise SecurityError(f"{identity.key}: not a PEM private key without a password ({exc})") from None
    public = serialization.PublicFormat.SubjectPublicKeyInfo
    if (key.public_key().public_bytes(serialization.Encoding.DER, public)
            != certificate.public_key().public_bytes(serialization.Encoding.DER, public)):
        raise SecurityError(f"{identity.key}: not the key of {identity.certificate}")
    return identity


def _signature_arguments(certificate: Any) -> tuple[Any, ...]:
    from cryptography.hazmat.primitives.asymmetric import ec

    return (ec.ECDSA(certificate.signature_hash_algorithm),)


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise SecurityError(f"{path}: no such file (omnitwin secure init makes it)") from None
    except OSError as exc:
        raise SecurityError(f"{path}: cannot read it: {exc.strerror}") from None


def _read_certificate(path: Path) -> Any:
    from cryptography import x509

    try:
        return x509.load_pem_x509_certificate(_read(path))
    except ValueError as exc:
        raise SecurityError(f"{path}: not a PEM certificate ({exc})") from None


def roles_in(directory: str | Path) -> list[str]:
    """The roles that have a certificate in ``directory`` (what the access rules name)."""
    found = []
    for path in sorted(Path(directory).glob("*.pem")):
        role = path.stem
        if role == "ca" or role.endswith("-key"):
            continue
        try:
            found.append(check_role(role))
        except SecurityError:
            continue
    return found


# -- Zenoh configuration ------------------------------------------------------------------------


def tls_settings(identity: Identity, paths_as: str | Path | None = None) -> dict[str, Any]:
    """Zenoh's ``transport/link/tls`` for ``identity``: the CA, the role's certificate and key
    for both ends of a link, mutual authentication, links closed when a certificate expires.
    ``paths_as``: the folder as another program will see it (a container's mount), if not here."""
    folder = Path(paths_as) if paths_as is not None else identity.directory.resolve()
    ca, cert, key = (str(folder / p.name) for p in (identity.ca, identity.certificate, identity.key))
    return {"root_ca_certificate": ca, "enable_mtls": True,
            "listen_certificate": cert, "listen_private_key": key,
            "connect_certificate": cert, "connect_private_key": key,
            "verify_name_on_connect": True, "close_link_on_expiration": True}


def served_roles(directory: str | Path, robots: Sequence[str] | None = None) -> list[str]:
    """The roles a server's (or a router's) rules name: the fixed ones, and the per-robot ones of
    ``robots`` (default: of every robot with a certificate in ``directory``)."""
    per_robot = ([f"{kind}-{rid}" for rid in robots for kind in ("bridge", "controller")] if robots is not None
                 else [r for r in roles_in(directory) if r not in FIXED_ROLES])
    return [*FIXED_ROLES, *per_robot]


def zenoh_config(identity: Identity, mode: str = "peer", listen: Sequence[str] = (), connect: Sequence[str] = (),
                 paths_as: str | Path | None = None, robots: Sequence[str] | None = None) -> dict[str, Any]:
    """The whole Zenoh configuration of a program joining as ``identity``'s role (JSON, which
    is JSON5): its mode and TLS endpoints, scouting off, TLS with mutual authentication and, for
    the server and a router, the access control of :func:`served_roles`."""
    if mode not in ("peer", "client", "router"):
        raise SecurityError(f"mode: one of peer, client, router, got {mode!r}")
    for ep in (*listen, *connect):
        if not ep.startswith("tls/"):
            raise SecurityError(f"{ep}: the secure profile links over TLS only (tls/HOST:PORT)")
    config: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tls": tls_settings(identity, paths_as)}},
    }
    if identity.role in ("server", "router"):
        config["access_control"] = access_control(served_roles(identity.directory, robots))
    return config


def dumps(config: dict[str, Any]) -> str:
    """``config`` as JSON5 text (plain JSON, indented)."""
    return json.dumps(config, indent=2)
