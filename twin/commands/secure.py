"""``twin secure``: certificates and the router's access control for a TLS twin.

``twin secure init DIR`` writes everything a secured twin needs:

- ``ca.pem`` / ``ca.key``: a private certificate authority (EC P-256). Only the CA signs; keep
  ``ca.key`` off the twin's machines (it is needed again only to issue new certificates).
- ``router.pem`` / ``router.key``: the router's certificate, with the given hosts (DNS names
  and IP addresses) as subject alternative names; clients check the router against them.
- ``<service>.pem`` / ``<service>.key`` for every service: client certificates whose subject
  common name is the service name. The router requires one (mutual TLS) and its access
  control knows the client by that name. The live views (the Rerun viewer and the Foxglove
  bridge, :data:`READ_ONLY`) get theirs too.
- ``acl.json5``: the router's ``access_control`` section (Zenoh 1.x): default deny; every
  service may subscribe to and receive everything under ``tethertwin/<twin>/`` and may put
  only its own keys (:data:`PUTS`) and declare only its own liveliness token; the views put
  nothing.

Keys are written 0600, the directory is created 0700. :class:`twin.bus.config.BusConfig` with
``tls_dir=DIR`` (and ``identity=<service>`` for a client) uses the files; see docs/security.md.

The pure helpers (:func:`make_ca`, :func:`make_cert`, :func:`acl_config`) do no I/O.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import json
import os
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from twin.bus.config import ACL_FILE, CA_NAME, ROUTER_IDENTITY, tls_files
from twin.bus.keys import ROOT, check_twin_id
from twin.contract import topology
from twin.contract.topology import SUPERVISOR

#: Identities that only watch: ``twin viewer`` and ``twin foxglove`` (their tokens are
#: ``alive/<name>``). They subscribe and put nothing at all.
READ_ONLY = ("viewer", "foxglove")
#: The twin's own processes: the simulated services, the recorder, the supervisor.
DEFAULT_SERVICES = ("disturbance", "winch", "uav", "planner", "recorder", "supervisor")
#: Identities ``twin secure init`` makes certificates for by default.
DEFAULT_IDENTITIES = (*DEFAULT_SERVICES, *READ_ONLY)
#: Names the router's certificate is valid for by default.
DEFAULT_HOSTS = ("127.0.0.1", "localhost")
CA_DAYS = 3650
CERT_DAYS = 825

#: Data keys (suffixes under ``tethertwin/<twin>/``) each service may put, beyond its own
#: ``health/<name>``, ``ack/<name>``, ``events`` and ``state/<name>`` (see :func:`allowed_puts`):
#: what :data:`twin.contract.topology.ROUTES` says it publishes, the table the twin runs on.
PUTS: dict[str, tuple[str, ...]] = {
    name: topology.provides(name) for name in (*topology.SERVICES, SUPERVISOR, "recorder")
}
#: Services that only listen: they put nothing but their own health report.
LISTEN_ONLY = frozenset({"recorder"})
#: Services that checkpoint their state on ``state/<name>`` (every simulated one).
CHECKPOINTED = frozenset(topology.SERVICES)
#: Where a zenoh.ext advanced publisher of key K keeps its machinery (cache queryable,
#: publisher token, heartbeat): ``K/@adv/...``; subscribers' queries go there too.
ADV = "@adv/**"

_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,62}$")
_RESERVED = frozenset({CA_NAME, ROUTER_IDENTITY, "acl"})

PrivateKey = ec.EllipticCurvePrivateKey


def check_service_name(name: str) -> str:
    """Return ``name`` if it can be a certificate identity and a key chunk; else ValueError."""
    if not _NAME.match(name):
        raise ValueError(
            f"service name must be lower-case letters, digits, '-' or '_' (at most 63), "
            f"got {name!r}"
        )
    if name in _RESERVED:
        raise ValueError(f"{name!r} is reserved for the twin's own files")
    return name


# -- certificates (pure) ---------------------------------------------------------------------


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "tethertwin"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _san(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def make_ca(
    common_name: str = "tethertwin CA", days: int = CA_DAYS
) -> tuple[PrivateKey, x509.Certificate]:
    """A new self-signed CA: (private key, certificate). It may sign leaves only."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    name = _name(common_name)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))  # tolerate clock skew between hosts
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(ski, critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def make_cert(
    ca_key: PrivateKey,
    ca_cert: x509.Certificate,
    common_name: str,
    *,
    hosts: Iterable[str] = (),
    server: bool = False,
    client: bool = True,
    days: int = CERT_DAYS,
) -> tuple[PrivateKey, x509.Certificate]:
    """A new leaf certificate signed by the CA: (private key, certificate).

    ``common_name`` is the subject CN (Zenoh's ACL matches clients on it). ``hosts`` (DNS
    names or IP addresses) go into the subject alternative names, which a client checks the
    server against; a client certificate gets its CN as a DNS name. ``server`` / ``client``
    select the extended key usages (TLS server and/or client authentication).
    """
    if not (server or client):
        raise ValueError("a certificate must be for a server, a client or both")
    hosts = list(hosts)
    if server and not hosts:
        raise ValueError("a server certificate needs at least one host name or IP address")
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    usages = [ExtendedKeyUsageOID.SERVER_AUTH] * server + [ExtendedKeyUsageOID.CLIENT_AUTH] * client
    sans = [_san(h) for h in dict.fromkeys(hosts or [common_name])]
    ca_ski = ca_cert.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(min(now + dt.timedelta(days=days), ca_cert.not_valid_after_utc))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=False,
                crl_sign=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        .add_extension(x509.SubjectAlternativeName(sans), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def key_pem(key: PrivateKey) -> bytes:
    """PKCS#8 PEM, unencrypted (Zenoh reads the key file without a passphrase)."""
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def cert_pem(cert: x509.Certificate) -> bytes:
    """The certificate as PEM."""
    return cert.public_bytes(serialization.Encoding.PEM)


# -- access control (pure) -------------------------------------------------------------------


def allowed_puts(service: str) -> list[str]:
    """Key suffixes ``service`` may put: its data keys, then its own health, ack and events.

    A service not in :data:`PUTS` (a device bridge, say) gets only the common ones; a view
    (:data:`READ_ONLY`) none.
    """
    if service in READ_ONLY:
        return []
    own = [f"health/{service}"]
    if service not in LISTEN_ONLY:
        own += [f"ack/{service}", "events"]
    if service in CHECKPOINTED:
        own.append(f"state/{service}")
    return list(dict.fromkeys([*PUTS.get(service, ()), *own]))


def acl_config(services: Sequence[str] = DEFAULT_IDENTITIES, twin_id: str = "*") -> dict[str, Any]:
    """The router's ``access_control`` section (Zenoh 1.x) for these services.

    Default deny. Every subject (a client certificate's common name) may declare subscribers
    and liveliness subscribers, query liveliness and receive puts and tokens on every key of
    the twin, and query advanced publishers' caches; each may put only :func:`allowed_puts`
    (with their advanced publishers' machinery under ``<key>/@adv/``; a view nothing) and
    declare only ``alive/<name>`` (with its zid chunk, ``alive/<name>/<zid>``,
    twin.bus.session).
    ``twin_id`` "*" matches every twin on the router; a twin id restricts the ACL to it.
    """
    if twin_id != "*":
        check_twin_id(twin_id)
    services = [check_service_name(s) for s in dict.fromkeys(services)]
    if not services:
        raise ValueError("no services")
    prefix = f"{ROOT}/{twin_id}"
    # "**" matches no "@adv" chunk: advanced publishers' keys are named explicitly.
    everything = [f"{prefix}/**", f"{prefix}/**/{ADV}"]
    rules: list[dict[str, Any]] = [
        {
            "id": "read",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": [
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
                "query",
            ],
            "key_exprs": everything,
        },
        {
            # What the router forwards to a subscriber, liveliness and cache replies.
            "id": "deliver",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "liveliness_token", "reply", "declare_queryable"],
            "key_exprs": everything,
        },
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for name in services:
        own = _put_rules(name, [f"{prefix}/{k}" for k in allowed_puts(name)])
        rules += own
        rules.append(
            {
                "id": f"alive-{name}",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["liveliness_token"],
                "key_exprs": [f"{prefix}/alive/{name}", f"{prefix}/alive/{name}/*"],
            }
        )
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append(
            {
                "id": f"policy-{name}",
                "rules": ["read", "deliver", *(r["id"] for r in own), f"alive-{name}"],
                "subjects": [name],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _put_rules(name: str, puts: list[str]) -> list[dict[str, Any]]:
    """The rules that let ``name`` put these keys (none for a view: a rule needs a key)."""
    if not puts:
        return []
    return [
        {
            "id": f"put-{name}",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put"],
            "key_exprs": puts,
        },
        {
            # An advanced publisher's cache queryable, replies, token and heartbeat.
            "id": f"cache-{name}",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put", "reply", "declare_queryable", "liveliness_token"],
            "key_exprs": [*puts, *(f"{k}/{ADV}" for k in puts)],
        },
    ]


def acl_text(acl: dict[str, Any]) -> str:
    """``acl`` as the JSON5 file ``twin secure init`` writes (a comment, then JSON)."""
    return (
        "// tethertwin: the Zenoh router's access_control section (written by twin secure init).\n"
        "// Clients are known by their certificate's common name; anything not allowed is\n"
        "// dropped silently at the router. twin.bus.session loads it for a router with tls_dir.\n"
        + json.dumps(acl, indent=2)
        + "\n"
    )


# -- files -----------------------------------------------------------------------------------


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.fchmod(fd, mode)  # also when the file existed with other bits
        os.write(fd, data)
    finally:
        os.close(fd)


def init(
    directory: str | Path,
    services: Sequence[str] = DEFAULT_IDENTITIES,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    *,
    twin_id: str = "*",
    days: int = CERT_DAYS,
    force: bool = False,
) -> dict[str, Path]:
    """Write the CA, the router's and every service's certificate and the ACL into ``directory``.

    Returns {what: path}. Refuses to overwrite existing files unless ``force`` (a new CA
    invalidates every certificate already handed out).
    """
    services = [check_service_name(s) for s in dict.fromkeys(services)]
    hosts = list(dict.fromkeys(h.strip() for h in hosts if h.strip()))
    if not services:
        raise ValueError("no services")
    if not hosts:
        raise ValueError("no hosts for the router's certificate")
    acl = acl_config(services, twin_id=twin_id)  # validates before anything is written
    root = Path(directory)
    targets = {"ca.pem": root / f"{CA_NAME}.pem", "ca.key": root / f"{CA_NAME}.key"}
    for ident in (ROUTER_IDENTITY, *services):
        files = tls_files(root, ident)
        targets[f"{ident}.pem"] = files["cert"]
        targets[f"{ident}.key"] = files["key"]
    targets[ACL_FILE] = root / ACL_FILE
    existing = [str(p) for p in targets.values() if p.exists()]
    if existing and not force:
        raise FileExistsError(
            f"{', '.join(existing)} exist already; pass force=True (--force) to replace them "
            "(certificates made with the old CA stop working)"
        )
    root.mkdir(mode=0o700, parents=True, exist_ok=True)
    ca_key, ca_cert = make_ca(days=max(days, CA_DAYS))
    _write(targets["ca.key"], key_pem(ca_key), 0o600)
    _write(targets["ca.pem"], cert_pem(ca_cert), 0o644)
    leaves = [(ROUTER_IDENTITY, True)] + [(s, False) for s in services]
    for ident, is_router in leaves:
        # The router's certificate also authenticates it as a client (router-to-router links).
        key, cert = make_cert(
            ca_key,
            ca_cert,
            f"tethertwin {ident}" if is_router else ident,
            hosts=hosts if is_router else (),
            server=is_router,
            client=True,
            days=days,
        )
        _write(targets[f"{ident}.key"], key_pem(key), 0o600)
        _write(targets[f"{ident}.pem"], cert_pem(cert), 0o644)
    _write(targets[ACL_FILE], acl_text(acl).encode(), 0o644)
    return targets


# -- command line ----------------------------------------------------------------------------


def _csv(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def _init_cli(args: argparse.Namespace) -> int:
    try:
        files = init(
            args.dir,
            services=args.services,
            hosts=args.hosts,
            twin_id=args.twin_id,
            days=args.days,
            force=args.force,
        )
    except (ValueError, FileExistsError, OSError) as exc:
        print(f"twin secure init: {exc}", file=sys.stderr)
        return 2
    root = Path(args.dir)
    print(f"wrote {len(files)} files to {root}/ (keys 0600)")
    print(
        f"  router host: ca.pem router.pem router.key {ACL_FILE}   (router valid for: "
        f"{', '.join(args.hosts)})"
    )
    for name in args.services:
        puts = ", ".join(allowed_puts(name)) or "nothing: it only watches"
        print(f"  {name} host: ca.pem {name}.pem {name}.key   (may put: {puts})")
    print("  ca.key: keep it off the twin's machines; it only signs new certificates")
    print(f"run: twin launch --secure {root}   (each service: twin service NAME --secure DIR)")
    return 0


def add_secure_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``twin secure`` (and ``twin secure init``) on the ``twin`` command."""
    p = subparsers.add_parser(
        "secure",
        help="certificates and access control for a TLS twin",
        description="Secure a twin's Zenoh network: mutual TLS (every process proves who it "
        "is with a certificate from the twin's own CA) and the router's access control (each "
        "service may publish only its own keys). See docs/security.md.",
    )
    p.set_defaults(func=None)
    sub = p.add_subparsers(dest="secure_command", metavar="COMMAND")
    i = sub.add_parser(
        "init",
        help="make a CA, router and service certificates and the router's ACL",
        description="Write into DIR: a CA (ca.pem, ca.key), the router's certificate valid "
        "for --hosts (router.pem, router.key), one client certificate per service whose "
        "common name is the service name (NAME.pem, NAME.key), and the router's access "
        "control (acl.json5: default deny; each service may put only its own keys, e.g. "
        "only the planner may put winch/command; the viewer and foxglove identities, "
        "for twin viewer and twin foxglove, put nothing; everyone may subscribe). Keys are "
        "written "
        "0600. Copy ca.pem + NAME.pem + NAME.key to the host of service NAME, ca.pem + "
        "router.* + acl.json5 to the router's host, and keep ca.key elsewhere. Then run "
        "twin launch --secure DIR.",
        epilog="example: twin secure init secrets --hosts 10.0.0.5,boat.local,127.0.0.1",
    )
    i.add_argument("dir", metavar="DIR", help="directory to write (created 0700)")
    i.add_argument(
        "--services",
        type=_csv,
        default=list(DEFAULT_IDENTITIES),
        metavar="A,B,...",
        help=f"identities to make client certificates for (default {','.join(DEFAULT_IDENTITIES)})",
    )
    i.add_argument(
        "--hosts",
        type=_csv,
        default=list(DEFAULT_HOSTS),
        metavar="H1,H2,...",
        help="DNS names and IP addresses clients reach the router by; clients check the "
        f"router's certificate against them (default {','.join(DEFAULT_HOSTS)})",
    )
    i.add_argument(
        "--twin-id",
        default="*",
        help="restrict the ACL to this twin id (default *: every twin on the router)",
    )
    i.add_argument(
        "--days", type=int, default=CERT_DAYS, help=f"certificate lifetime (default {CERT_DAYS})"
    )
    i.add_argument("--force", action="store_true", help="replace existing files (a new CA)")
    i.set_defaults(func=_init_cli)
    return p


if __name__ == "__main__":  # python -m twin.commands.secure init DIR ... (same as twin secure init)
    _p = argparse.ArgumentParser(prog="twin")
    add_secure_cli(_p.add_subparsers(dest="command", required=True))
    _args = _p.parse_args(["secure", *sys.argv[1:]])
    if _args.func is None:
        _p.parse_args(["secure", "--help"])
    sys.exit(_args.func(_args))
