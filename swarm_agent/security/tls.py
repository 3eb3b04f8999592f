"""Zenoh's own transport security for a swarm around a router: TLS with a certificate per
session, and the router's access control that lets each vehicle publish only under its own keys
(docs/security.md, "The router").

Certificates (``generate_tls``, in the keys directory; ``*.tls.key`` and ``ca.key`` secret):

    ca.pem, ca.key                 the swarm's certificate authority
    router.pem, router.tls.key     the router's (its host names and addresses as alternative names)
    <name>.pem, <name>.tls.key     a client's, common name <name>: vehicle-<id>, observer, simulator,
                                   ground-station

What each common name may do at the router (``access_control``; everything else is denied):

    vehicle-<id>     put its states (state/<id>, state/<cell>/<id>) and hold its liveliness token;
                     subscribe to the swarm's states and tokens
    observer,        subscribe to everything of the swarm (a recorder, an operator's display)
    ground-station
    simulator        put ground truth (truth/<sysid>), simulations only
"""

from __future__ import annotations

import datetime
import ipaddress
from pathlib import Path
from typing import Iterable

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarm_agent.security.keys import write_private

READERS = ("observer", "ground-station")
TRUTH_WRITER = "simulator"
VALID_DAYS = 365


def vehicle_name(vehicle_id: int) -> str:
    return f"vehicle-{vehicle_id}"


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _pem_key(key) -> str:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption()).decode()


def _alt_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _certificate(cn: str, key, issuer: x509.Name, issuer_key, *, ca: bool, usage=None, hosts: Iterable[str] = ()):
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(issuer).public_key(key.public_key())
               .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
               .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
               .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if usage is not None:
        builder = builder.add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
    alt = [_alt_name(h) for h in hosts] or ([] if ca else [x509.DNSName(cn)])
    if alt:
        builder = builder.add_extension(x509.SubjectAlternativeName(alt), critical=False)
    return builder.sign(issuer_key, hashes.SHA256())


def generate_tls(out_dir: str | Path, client_names: Iterable[str], router_hosts: Iterable[str]) -> None:
    """A certificate authority, the router's certificate for ``router_hosts``, one client
    certificate per name. Keys are written mode 600."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _certificate("swarm-ca", ca_key, _name("swarm-ca"), ca_key, ca=True)
    (out / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    write_private(out / "ca.key", _pem_key(ca_key))
    leaves = [("router", ExtendedKeyUsageOID.SERVER_AUTH, tuple(router_hosts))]
    leaves += [(n, ExtendedKeyUsageOID.CLIENT_AUTH, ()) for n in client_names]
    for cn, usage, hosts in leaves:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _certificate(cn, key, ca.subject, ca_key, ca=False, usage=usage, hosts=hosts)
        (out / f"{cn}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        write_private(out / f"{cn}.tls.key", _pem_key(key))


def client_tls(keys_dir: str | Path, name: str) -> dict[str, object]:
    """``ZenohSettings.extra_json5`` for a client connecting to the router as ``name``."""
    d = Path(keys_dir).resolve()
    return {"transport/link/tls/root_ca_certificate": str(d / "ca.pem"),
            "transport/link/tls/connect_certificate": str(d / f"{name}.pem"),
            "transport/link/tls/connect_private_key": str(d / f"{name}.tls.key"),
            "transport/link/tls/enable_mtls": True}


def router_tls(keys_dir: str | Path) -> dict[str, object]:
    """The router's side: its certificate, and client certificates required (mutual TLS)."""
    d = Path(keys_dir).resolve()
    return {"transport/link/tls/root_ca_certificate": str(d / "ca.pem"),
            "transport/link/tls/listen_certificate": str(d / "router.pem"),
            "transport/link/tls/listen_private_key": str(d / "router.tls.key"),
            "transport/link/tls/enable_mtls": True}


def check_router_tls(keys_dir: str | Path) -> None:
    """The router's certificate, its key and the authority's certificate read and matched;
    ValueError or OSError naming the file that is not."""
    d = Path(keys_dir)
    ca = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    cert = x509.load_pem_x509_certificate((d / "router.pem").read_bytes())
    key = serialization.load_pem_private_key((d / "router.tls.key").read_bytes(), password=None)
    if cert.public_key().public_numbers() != key.public_key().public_numbers():
        raise ValueError(f"{d / 'router.tls.key'} is not the key of {d / 'router.pem'}")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise ValueError(f"{d / 'router.pem'} is not issued by {d / 'ca.pem'}") from None


_SUBSCRIBE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
_DELIVER = ["put", "delete", "liveliness_token", *_SUBSCRIBE]


def access_control(swarm_id: str, vehicle_ids: Iterable[int]) -> dict:
    """The router's ``access_control`` table (Zenoh's format), default deny."""
    swarm = f"swarm/{swarm_id}"
    ids = sorted(set(vehicle_ids))
    rules = [
        # what the router may send any admitted client: the swarm's samples, tokens, declarations
        {"id": "deliver", "messages": _DELIVER, "flows": ["egress"], "permission": "allow", "key_exprs": [f"{swarm}/**"]},
        {"id": "subscribe", "messages": _SUBSCRIBE, "flows": ["ingress"], "permission": "allow",
         "key_exprs": [f"{swarm}/**"]},
        {"id": "truth", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [f"{swarm}/truth/*"]},
    ]
    subjects = [{"id": "readers", "cert_common_names": list(READERS)},
                {"id": "simulator", "cert_common_names": [TRUTH_WRITER]}]
    policies = [{"rules": ["deliver", "subscribe"], "subjects": ["readers"]},
                {"rules": ["deliver", "subscribe", "truth"], "subjects": ["simulator"]}]
    for vid in ids:
        rules.append({"id": f"own-{vid}", "messages": ["put", "delete", "liveliness_token"], "flows": ["ingress"],
                      "permission": "allow",
                      "key_exprs": [f"{swarm}/state/{vid}", f"{swarm}/state/*/{vid}", f"{swarm}/alive/{vid}"]})
        subjects.append({"id": vehicle_name(vid), "cert_common_names": [vehicle_name(vid)]})
        policies.append({"rules": ["deliver", "subscribe", f"own-{vid}"], "subjects": [vehicle_name(vid)]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


__all__ = ["READERS", "TRUTH_WRITER", "access_control", "check_router_tls", "client_tls", "generate_tls", "router_tls",
           "vehicle_name"]
