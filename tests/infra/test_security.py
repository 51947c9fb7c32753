"""The secure profile's files and rules: certificates per role, the checks that name a bad
file, and the access rules generated from one table of grants."""

from __future__ import annotations

import datetime
import shutil
import stat

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from twin.infra import SecurityError, SessionError, load_identity, make_config, security


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("certs")
    security.init(folder, robots=["robot0", "robot1"], hosts=["localhost", "127.0.0.1", "twin"])
    return folder


def _certificate(path):
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_init_writes_a_ca_and_a_certificate_per_role(certs):
    roles = ["server", "router", "operator", "observer", "bridge-robot0", "controller-robot0", "bridge-robot1",
             "controller-robot1"]
    assert sorted(security.roles_in(certs)) == sorted(roles)
    ca = _certificate(certs / "ca.pem")
    for role in roles:
        cert = _certificate(certs / f"{role}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == role
        assert cert.issuer == ca.subject
        assert stat.S_IMODE((certs / f"{role}-key.pem").stat().st_mode) == 0o600
        assert load_identity(certs, role).certificate == certs / f"{role}.pem"
    assert stat.S_IMODE((certs / "ca-key.pem").stat().st_mode) == 0o600
    names = _certificate(certs / "server.pem").extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(names.get_values_for_type(x509.DNSName)) == {"localhost", "twin"}
    assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    with pytest.raises(SecurityError, match="exists: a new CA would make every certificate"):
        security.init(certs)


def test_a_file_that_cannot_be_used_is_named(certs, tmp_path):
    with pytest.raises(SecurityError, match="no such certificate folder"):
        load_identity(tmp_path / "nowhere", "observer")
    with pytest.raises(SecurityError, match="unknown role 'admin'"):
        load_identity(certs, "admin")
    folder = tmp_path / "copy"
    shutil.copytree(certs, folder)
    (folder / "operator.pem").unlink()
    with pytest.raises(SecurityError, match=f"{folder / 'operator.pem'}: no such file"):
        load_identity(folder, "operator")
    shutil.copy(folder / "observer.pem", folder / "operator.pem")  # someone else's certificate
    with pytest.raises(SecurityError, match="the certificate of 'observer', not of role 'operator'"):
        load_identity(folder, "operator")
    other = tmp_path / "other"
    security.init(other, robots=[])
    for name in ("observer.pem", "observer-key.pem"):
        shutil.copy(other / name, folder / name)  # a certificate from another CA, with its key
    with pytest.raises(SecurityError, match="not signed by the certificate authority"):
        load_identity(folder, "observer")
    shutil.copy(certs / "observer.pem", folder / "observer.pem")  # the right certificate, another's key
    with pytest.raises(SecurityError, match=r"observer-key\.pem: not the key of"):
        load_identity(folder, "observer")
    shutil.copy(certs / "observer-key.pem", folder / "observer-key.pem")
    (folder / "observer-key.pem").chmod(0o644)
    with pytest.raises(SecurityError, match=r"a private key others may read \(mode 0644\): chmod 600"):
        load_identity(folder, "observer")
    (folder / "observer-key.pem").chmod(0o600)
    assert load_identity(folder, "observer").role == "observer"
    later = datetime.datetime.now(datetime.UTC) + datetime.timedelta(days=400)
    with pytest.raises(SecurityError, match=r"observer\.pem: expired on"):
        load_identity(folder, "observer", now=later)
    (folder / "ca.pem").write_text("not a certificate")
    with pytest.raises(SecurityError, match=r"ca\.pem: not a PEM certificate"):
        load_identity(folder, "observer")


def test_the_rules_come_from_the_grants():
    rules = security.access_control(security.served_roles(".", ["robot0"]))
    assert rules["default_permission"] == "deny" and rules["enabled"]
    by_role = {p["subjects"][0]: [r for r in rules["rules"] if r["id"] in p["rules"]] for p in rules["policies"]}
    assert set(by_role) == {"server", "router", "operator", "observer", "bridge-robot0", "controller-robot0"}
    assert {s["id"]: s["cert_common_names"] for s in rules["subjects"]}["operator"] == ["operator"]

    def allowed(role: str, flow: str, message: str) -> set[str]:
        return {k for r in by_role[role] if flow in r["flows"] and message in r["messages"] for k in r["key_exprs"]}

    assert allowed("observer", "ingress", "query") == {"omnitwin/*/info"}
    assert allowed("operator", "ingress", "query") == {"omnitwin/*/info", "omnitwin/*/cmd/**"}
    assert allowed("observer", "ingress", "declare_subscriber") == {"omnitwin/*/state", "omnitwin/@fleet/*/state",
                                                                    "omnitwin/*/estimate"}
    for role in ("observer", "operator", "bridge-robot0", "controller-robot0"):
        assert not allowed(role, "ingress", "declare_queryable") and not allowed(role, "ingress", "reply")
    for role in ("observer", "operator", "controller-robot0"):
        assert not allowed(role, "ingress", "liveliness_token")
    assert allowed("bridge-robot0", "ingress", "put") == {"omnitwin/robot0/hw/counts", "omnitwin/robot0/plant/torque"}
    assert allowed("bridge-robot0", "ingress", "liveliness_token") == {"omnitwin/robot0/bridge/alive"}
    assert allowed("controller-robot0", "ingress", "put") == {"omnitwin/robot0/hw/dac"}
    assert allowed("server", "ingress", "put") == {"omnitwin/**"}


def test_configs_use_tls_with_mutual_authentication(certs):
    server = security.zenoh_config(load_identity(certs, "server"), listen=["tls/127.0.0.1:7447"], robots=["robot0"])
    tls = server["transport"]["link"]["tls"]
    assert tls["enable_mtls"] and tls["root_ca_certificate"] == str((certs / "ca.pem").resolve())
    assert tls["listen_certificate"].endswith("server.pem") and server["access_control"]["default_permission"] == "deny"
    observer = security.zenoh_config(load_identity(certs, "observer"), mode="client", connect=["tls/twin:7447"],
                                     paths_as="/certs")
    assert "access_control" not in observer and observer["transport"]["link"]["tls"]["connect_certificate"] == \
        "/certs/observer.pem"
    with pytest.raises(SecurityError, match="TLS only"):
        security.zenoh_config(load_identity(certs, "observer"), connect=["tcp/127.0.0.1:7447"])
    with pytest.raises(SessionError, match="TLS only"):
        make_config(connect="tcp/127.0.0.1:7447", identity=load_identity(certs, "observer"))


def test_issue_rotates_a_role_with_the_same_ca_and_the_others_keep_working(certs, tmp_path):
    """``omnitwin secure issue``: a new key and certificate for one role; a twin still on its old
    server certificate takes the rotated operator (same CA), and a folder without the CA's key
    cannot issue."""
    from tests.serving import running_server
    from twin.service import TwinClient
    from twin.service.config import ServerConfig

    folder = tmp_path / "rotated"
    shutil.copytree(certs, folder)
    old = _certificate(folder / "operator.pem")
    old_key = (folder / "operator-key.pem").read_bytes()
    written = security.issue(folder, ["operator"], days=30)
    assert sorted(p.name for p in written) == ["operator-key.pem", "operator.pem"]
    new = _certificate(folder / "operator.pem")
    assert new.serial_number != old.serial_number and (folder / "operator-key.pem").read_bytes() != old_key
    assert new.issuer == _certificate(folder / "ca.pem").subject
    left = new.not_valid_after_utc - datetime.datetime.now(datetime.UTC)
    assert datetime.timedelta(days=29) < left <= datetime.timedelta(days=30)
    assert _certificate(folder / "server.pem") == _certificate(certs / "server.pem")  # untouched
    with running_server(ServerConfig(scenario="table3", secure=folder)) as server:
        with TwinClient(server.config.listen[0], secure=folder, role="operator", timeout=10) as client:
            assert client.pause()["clock"] == "paused"
    (folder / "ca-key.pem").unlink()
    with pytest.raises(SecurityError, match=r"ca-key\.pem: no such file"):
        security.issue(folder, ["observer"])


def test_docs_hold_the_rules_as_shipped():
    """docs/security.md shows rules_markdown() (scripts/protocol_docs.py writes it)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "security.md").read_text()
    assert security.rules_markdown() in text


def test_a_new_ca_issues_every_role_of_the_folder_again(certs, tmp_path):
    """``init --force`` leaves no certificate signed by the old CA (robot1's roles included,
    though only the default robot0 is named)."""
    folder = tmp_path / "renewed"
    shutil.copytree(certs, folder)
    security.init(folder, force=True)
    ca = _certificate(folder / "ca.pem")
    assert ca != _certificate(certs / "ca.pem")
    for role in security.roles_in(folder):
        assert _certificate(folder / f"{role}.pem").issuer == ca.subject
        load_identity(folder, role)
    assert "bridge-robot1" in security.roles_in(folder)
