"""Secure mode's Zenoh side: per-process credentials, the router's users and ACL, TLS.

``corral up --secure`` (or ``corral credentials`` for processes started by hand) writes
into a folder, with :func:`write_secrets`:

- ``credentials/<role>-<id>.json``: ``{"user": ..., "password": ...}`` for every process
  of the swarm (:func:`corral.acl.principals`), a fresh random password each
  (``secrets``), mode 0600 in a 0700 folder;
- ``router-users.txt``: the router's dictionary (``user:password`` lines), mode 0600;
- ``router-acl.json``: the router's ``access_control`` config (:func:`corral.acl.access_control`).

A process is given the *path* of its credential file (``--credentials FILE``), never a
secret on its command line; :func:`with_credentials` puts the user and password into its
``zenoh.Config`` (``transport/auth/usrpwd``). :func:`secure_router_config` gives the
router the dictionary, the ACL and, for ``tls/`` endpoints, its certificate and key;
:func:`with_tls_ca` gives a client the CA that signed the router's certificate.
See docs/security.md.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Optional

import zenoh

from corral.acl import Ros2Access, access_control, principals, user_name

CREDENTIALS = "credentials"
USERS_FILE = "router-users.txt"
ACL_FILE = "router-acl.json"


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` readable by its owner only (0600 from creation on)."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)  # whatever the umask


def credential_path(folder: Path, role: str, ident: str | int) -> Path:
    return Path(folder) / CREDENTIALS / f"{user_name(role, ident)}.json"


def write_secrets(folder: Path, swarm: str, ids: Sequence[int], ros2: Optional[Ros2Access] = None) -> None:
    """Credentials for every process, the router's dictionary and its ACL, into ``folder``
    (with ``ros2``: the ROS 2 bridge's ``ros2-0`` and the ROS 2 machines' ``ros2-node-0``)."""
    import secrets  # (here, not at the top: it loads OpenSSL, 4.5 MB in every agent that imports this module)

    folder = Path(folder)
    creds = folder / CREDENTIALS
    creds.mkdir(parents=True, exist_ok=True)
    os.chmod(creds, 0o700)
    lines = []
    for role, ident in principals(ids, ros2):
        user, password = user_name(role, ident), secrets.token_hex(24)
        _write_private(credential_path(folder, role, ident), json.dumps({"user": user, "password": password}))
        lines.append(f"{user}:{password}\n")
    _write_private(folder / USERS_FILE, "".join(lines))
    (folder / ACL_FILE).write_text(json.dumps(access_control(swarm, list(ids), ros2), indent=1))


def read_credentials(path: str | Path) -> tuple[str, str]:
    """(user, password) of a credential file."""
    data = json.loads(Path(path).read_text())
    return str(data["user"]), str(data["password"])


def with_credentials(conf: zenoh.Config, path: Optional[str | Path]) -> zenoh.Config:
    """``conf`` authenticating with the user and password of credential file ``path`` (if any)."""
    if path is not None:
        user, password = read_credentials(path)
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return conf


def with_tls_ca(conf: zenoh.Config, ca: Optional[str | Path]) -> zenoh.Config:
    """``conf`` trusting only the CA certificate ``ca`` (PEM) on its ``tls/`` links (if given)."""
    if ca is not None:
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(Path(ca).resolve())))
    return conf


def secure_router_config(
    conf: zenoh.Config,
    *,
    users: Optional[str | Path] = None,
    acl: Optional[str | Path] = None,
    tls_cert: Optional[str | Path] = None,
    tls_key: Optional[str | Path] = None,
) -> zenoh.Config:
    """A router's ``conf`` with the user dictionary ``users`` (every link must authenticate),
    the ACL file ``acl`` (JSON, the ``access_control`` object) and, for ``tls/`` listen
    endpoints, its certificate and private key (PEM)."""
    if users is not None:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(Path(users).resolve())))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(json.loads(Path(acl).read_text())))
    if tls_cert is not None:
        conf.insert_json5("transport/link/tls/listen_certificate", json.dumps(str(Path(tls_cert).resolve())))
    if tls_key is not None:
        conf.insert_json5("transport/link/tls/listen_private_key", json.dumps(str(Path(tls_key).resolve())))
    return conf
