"""``drmpc zenoh-config``: per-process Zenoh configurations, with mutual TLS and access control (``--tls``).

One JSON5 file per process (the recorder and every agent): peer mode, multicast scouting off, each process
listening on its own endpoint (loopback unless ``hosts`` says otherwise) and connecting to every other one.
With ``tls``:

* a new certificate authority (``ca.pem``; its key ``ca.key`` belongs on no robot) and, per process, a key and
  a certificate whose common name is the process's name (the agent id, or ``recorder``), valid for its host;
* ``transport.link.tls`` with mutual authentication (``enable_mtls``) and name verification, and only the
  ``tls`` protocol allowed: a peer without a certificate of this CA cannot even connect;
* ``access_control`` with ``default_permission: deny`` and one subject per certificate common name. Every
  process accepts from agent ``X`` only: publications under ``drmpc/<run>/agent/X/**``, the liveliness token
  ``drmpc/<run>/alive/X`` and the query ``drmpc/<run>/initial/X``; from the recorder only its queryable and
  replies under ``drmpc/<run>/initial/**`` and its token; from every member subscriptions and liveliness
  queries under ``drmpc/<run>/**``. So an agent's messages under another's key never reach anyone, whatever
  the sender's own configuration says (the rules are enforced by the receivers, on ingress).

Uses the ``cryptography`` package (in the ``zenoh`` extra); nothing is downloaded.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import MissingExtra
from .bus import check_run_id

MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


def acl_rules(names: Sequence[str], run_id: str) -> dict[str, Any]:
    """The ``access_control`` section (see the module docstring); ``names`` are the agent ids."""
    pre = f"drmpc/{run_id}"
    rules: list[dict[str, Any]] = [
        {
            "id": "members-read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": [f"{pre}/**"],
        },
        {
            "id": "members-send",
            "permission": "allow",
            "flows": ["egress"],
            "messages": list(MESSAGES),
            "key_exprs": [f"{pre}/**"],
        },
        {
            "id": "recorder-own",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_queryable", "reply"],
            "key_exprs": [f"{pre}/initial/**"],
        },
        {
            "id": "recorder-token",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["liveliness_token"],
            "key_exprs": [f"{pre}/alive/recorder"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": "recorder", "cert_common_names": ["recorder"]}]
    policies: list[dict[str, Any]] = [
        {
            "id": "recorder",
            "rules": ["members-read", "members-send", "recorder-own", "recorder-token"],
            "subjects": ["recorder"],
        }
    ]
    for name in names:
        rules += [
            {
                "id": f"{name}-own-keys",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put"],
                "key_exprs": [f"{pre}/agent/{name}/**"],
            },
            {
                "id": f"{name}-token",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["liveliness_token"],
                "key_exprs": [f"{pre}/alive/{name}"],
            },
            {
                "id": f"{name}-initial",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["query"],
                "key_exprs": [f"{pre}/initial/{name}"],
            },
        ]
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append(
            {
                "id": name,
                "rules": ["members-read", "members-send", f"{name}-own-keys", f"{name}-token", f"{name}-initial"],
                "subjects": [name],
            }
        )
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def _ip_or_dns(host: str) -> Any:
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def make_pki(out: Path, hosts: dict[str, str], days: int = 365) -> dict[str, dict[str, Path]]:
    """A CA and per-name certificates (common name = the name, subject alternative names = its host and
    localhost/127.0.0.1), EC P-256, for both server and client authentication. Keys are written 0600."""
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError:
        raise MissingExtra("zenoh", "cryptography", "drmpc zenoh-config --tls") from None

    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)

    def save_key(key: Any, path: Path) -> Path:
        data = key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return path

    def save_cert(cert: Any, path: Path) -> Path:
        path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        return path

    def usage(ca: bool) -> Any:
        return x509.KeyUsage(
            digital_signature=True,
            key_cert_sign=ca,
            crl_sign=ca,
            content_commitment=False,
            key_encipherment=False,
            data_encipherment=False,
            key_agreement=False,
            encipher_only=False,
            decipher_only=False,
        )

    out.mkdir(parents=True, exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "drmpc CA")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(usage(True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    files: dict[str, dict[str, Path]] = {
        "ca": {"cert": save_cert(ca, out / "ca.pem"), "key": save_key(ca_key, out / "ca.key")}
    }
    for name, host in hosts.items():
        key = ec.generate_private_key(ec.SECP256R1())
        sans = {("dns", "localhost"), ("ip", "127.0.0.1")}
        alt = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
        h = _ip_or_dns(host)
        tag = ("ip", host) if isinstance(h, x509.IPAddress) else ("dns", host)
        if tag not in sans:
            alt.append(h)
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(usage(False), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256())
        )
        files[name] = {"cert": save_cert(cert, out / f"{name}.pem"), "key": save_key(key, out / f"{name}.key")}
    return files


def tls_transport(files: dict[str, dict[str, Path]], name: str) -> dict[str, Any]:
    """The ``transport`` section of process ``name`` with mutual TLS (``files`` from :func:`make_pki`): only
    the ``tls`` protocol, its key and certificate both ways, the CA as the only root, names verified. Used by
    every configuration drmpc writes (this module's and ``drmpc.ros``'s), so certificates are made and wired
    in one place."""
    f = files[name]
    return {
        "link": {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": str(files["ca"]["cert"]),
                "listen_private_key": str(f["key"]),
                "listen_certificate": str(f["cert"]),
                "connect_private_key": str(f["key"]),
                "connect_certificate": str(f["cert"]),
                "enable_mtls": True,
                "verify_name_on_connect": True,
            },
        }
    }


def config_for(
    name: str,
    endpoints: dict[str, str],
    *,
    run_id: str,
    agent_ids: Sequence[str],
    tls_files: dict[str, dict[str, Path]] | None = None,
    listen_host: str | None = None,
) -> dict[str, Any]:
    """The configuration of process ``name`` (an agent id or ``recorder``) as a dict."""
    own = endpoints[name]
    listen = own
    if listen_host is not None:
        proto, _, rest = own.partition("/")
        listen = f"{proto}/{listen_host}:{rest.rsplit(':', 1)[1]}"
    cfg: dict[str, Any] = {
        "mode": "peer",
        "listen": {"endpoints": [listen]},
        "connect": {"endpoints": [ep for n, ep in endpoints.items() if n != name]},
        "scouting": {"multicast": {"enabled": False}},
    }
    if tls_files is not None:
        cfg["transport"] = tls_transport(tls_files, name)
        cfg["access_control"] = acl_rules(agent_ids, run_id)
    return cfg


def write_configs(
    agent_ids: Sequence[str],
    out: str | os.PathLike[str],
    *,
    run_id: str = "default",
    tls: bool = False,
    hosts: dict[str, str] | None = None,
    default_host: str = "127.0.0.1",
    base_port: int = 7447,
    ports: Sequence[int] | None = None,
) -> dict[str, Path]:
    """Write ``<name>.json5`` for the recorder and every agent (and the PKI with ``tls``) into ``out``.

    ``hosts``: the address of each process's machine (default ``default_host``, loopback); process k
    (recorder 0, then the agents in scenario order) listens on ``base_port + k``, or on ``ports[k]`` when
    ``ports`` is given (``drmpc launch`` passes ports it found free).
    """
    check_run_id(run_id)
    hosts = dict(hosts or {})
    names = ["recorder", *agent_ids]
    for n in hosts:
        if n not in names:
            raise ValueError(f"--host {n}: not the recorder or an agent ({', '.join(names)})")
    host = {n: hosts.get(n, default_host) for n in names}
    proto = "tls" if tls else "tcp"
    if ports is not None and len(ports) != len(names):
        raise ValueError(f"{len(ports)} ports for {len(names)} processes (the recorder and every agent)")
    endpoints = {}
    for k, n in enumerate(names):
        h = host[n]
        h = f"[{h}]" if ":" in h else h
        endpoints[n] = f"{proto}/{h}:{base_port + k if ports is None else int(ports[k])}"
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    files = make_pki(d, host) if tls else None
    paths: dict[str, Path] = {}
    for n in names:
        cfg = config_for(n, endpoints, run_id=run_id, agent_ids=agent_ids, tls_files=files)
        head = f"// drmpc zenoh-config: {n} of run {run_id!r} (listen {endpoints[n]})\n" + (
            "// mutual TLS; access control: this process accepts from each agent only its own keys\n" if tls else ""
        )
        p = d / f"{n}.json5"
        p.write_text(head + json.dumps(cfg, indent=2) + "\n", encoding="utf-8")
        paths[n] = p
    if files is not None:
        for n, f in files.items():
            paths[f"{n}.pem"] = f["cert"]
    return paths
