"""A CA and a router certificate for Zenoh's ``tls/`` links (secure mode between machines;
docs/security.md): ``corral certs`` writes them, ``corral up --secure`` makes its own.

Writes ``ca.pem`` (the CA's certificate: give it to every client, ``--tls-ca``),
``ca-key.pem`` (keep it, or delete it once the router's certificate is made),
``router.pem`` and ``router-key.pem`` (the router's ``--tls-cert`` / ``--tls-key``). Keys
are ECDSA P-256 (PKCS#8 PEM), mode 0600. The router's certificate names ``localhost``,
``127.0.0.1`` and every ``--host`` (an IP address or a DNS name: the address the clients
connect to, which they check). Valid for ``days`` (default 30). Made with the Python
``cryptography`` package.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Sequence
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CA, CA_KEY, ROUTER, ROUTER_KEY = "ca.pem", "ca-key.pem", "router.pem", "router-key.pem"


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [x509.NameAttribute(NameOID.ORGANIZATION_NAME, "corral"), x509.NameAttribute(NameOID.COMMON_NAME, common_name)]
    )


def _san(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(
            key.private_bytes(
                serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
            )
        )


def make_certs(out: Path, hosts: Sequence[str] = (), *, days: int = 30) -> dict[str, Path]:
    """The CA and the router's certificate for ``hosts`` (plus localhost, 127.0.0.1) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name("corral CA")
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True
        )  # key_cert_sign, crl_sign
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    names = list(dict.fromkeys(["localhost", "127.0.0.1", *hosts]))
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(names[-1] if hosts else "localhost"))
        .issuer_name(ca_name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(True, False, True, False, False, False, False, False, False), critical=True
        )  # digital_signature, key_agreement
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName([_san(h) for h in names]), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    paths = {name: out / name for name in (CA, CA_KEY, ROUTER, ROUTER_KEY)}
    paths[CA].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    paths[ROUTER].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(paths[CA_KEY], ca_key)
    _write_key(paths[ROUTER_KEY], key)
    return paths
