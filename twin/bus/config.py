"""A session's Zenoh configuration (:class:`BusConfig`, :func:`make_config`): mode, endpoints,
lease, and mutual TLS with the router's access control (files written by ``twin secure
init``, twin/commands/secure.py)."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext

from twin.bus.keys import check_twin_id

log = logging.getLogger(__name__)
MODES = ("client", "peer", "router")
LEASE_MS = 5000
"""Default link lease (ms): long enough that a busy machine never drops a live link (issue 11).
A death is found from the process (the launcher) or its closed socket, not from the lease."""
#: Missed keep-alives per lease before a link is declared dead (lease / 4 between messages).
KEEP_ALIVE = 4

#: Samples an advanced publisher keeps for late or restarted subscribers: 10 s at 50 Hz.
CACHE_SAMPLES = 500
#: Period (s) of an advanced publisher's heartbeat: subscribers detect a lost last sample.
HEARTBEAT_S = 0.5


@dataclass
class BusConfig:
    """How a process joins the twin's Zenoh network.

    twin_id:  namespace chunk, keys live under ``tethertwin/<twin_id>/``.
    mode:     "client" (services), "router" (the launcher), or "peer".
    connect:  endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
    listen:   endpoints to listen on (router); empty means none, never Zenoh's 0.0.0.0 default.
    lease_ms: link lease (ms): a link silent this long is closed. 5 s by default
              (:data:`LEASE_MS`), so load never closes a live link.
    tls_dir:  directory written by ``twin secure init`` (twin/commands/secure.py): mutual TLS
              and, on a router, the access control in ``acl.json5``. ``tcp/`` endpoints become
              ``tls/`` (same host and port); other protocols are refused, and only TLS links
              are accepted. A router presents ``router.pem`` and requires a client
              certificate from the twin's CA; a client presents ``<identity>.pem`` and checks
              the router's certificate against ``ca.pem`` and the endpoint's host name or IP.
              Client and router modes only (a peer could link to peers past the router's ACL).
    identity: whose certificate a client presents (the service name: the ACL knows it by its
              common name); required for a client with tls_dir. A router uses ``router``
              unless told otherwise.
    cache_samples: publishers are zenoh.ext advanced publishers keeping this many samples
              per key for subscribers that missed them (a restarted recorder), with publisher
              detection and a heartbeat; 0 makes plain publishers (source info stamped
              explicitly, nothing cached).
    """

    twin_id: str = "default"
    mode: str = "client"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    lease_ms: int = LEASE_MS
    tls_dir: str | None = None
    identity: str | None = None
    cache_samples: int = CACHE_SAMPLES


def _validate(cfg: BusConfig) -> None:
    check_twin_id(cfg.twin_id)
    if cfg.mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {cfg.mode!r}")
    if cfg.mode == "client" and not cfg.connect:
        raise ValueError("a client needs connect endpoints (multicast scouting is off)")
    if cfg.mode == "router" and not cfg.listen:
        raise ValueError("a router needs listen endpoints")
    if cfg.lease_ms < 100:
        raise ValueError(f"lease_ms must be >= 100, got {cfg.lease_ms}")
    if cfg.cache_samples < 0:
        raise ValueError(f"cache_samples must be >= 0, got {cfg.cache_samples}")
    if cfg.tls_dir is not None:
        if cfg.mode == "peer":
            raise ValueError("TLS (tls_dir) supports client and router modes, not peer")
        if cfg.mode == "client" and not cfg.identity:
            raise ValueError("a TLS client needs an identity (the service whose certificate)")


def make_config(cfg: BusConfig) -> zenoh.Config:
    """The Zenoh config for ``cfg``: explicit endpoints, no multicast, < 1 s failure detection."""
    _validate(cfg)
    zc = zenoh.Config()

    def put(path: str, value: Any) -> None:
        zc.insert_json5(path, json.dumps(value))

    tls = cfg.tls_dir is not None
    put("mode", cfg.mode)
    put("connect/endpoints", [tls_endpoint(e) for e in cfg.connect] if tls else list(cfg.connect))
    # Explicit, even when empty: a router's default listens on tcp/[::]:7447 (all interfaces).
    put("listen/endpoints", [tls_endpoint(e) for e in cfg.listen] if tls else list(cfg.listen))
    put("scouting/multicast/enabled", False)
    # Without multicast nothing is scouted, and the default delay makes a router's or peer's
    # open() wait 500 ms for nothing.
    put("scouting/delay", 0)
    # Clients learn everything from their router; gossip only helps peers find each other
    # through a router, so keep it for peer and router modes.
    put("scouting/gossip/enabled", cfg.mode != "client")
    put("transport/link/tx/lease", cfg.lease_ms)
    put("transport/link/tx/keep_alive", KEEP_ALIVE)
    if tls:
        _configure_tls(cfg, zc, put)
    return zc


# -- TLS and access control (files written by ``twin secure init``, twin/commands/secure.py) --

#: Base name of the CA's files in a tls_dir (``ca.pem``; ``ca.key`` never leaves the operator).
CA_NAME = "ca"
#: Identity (file base name) of the router's certificate.
ROUTER_IDENTITY = "router"
#: The router's access_control section (JSON5) in a tls_dir.
ACL_FILE = "acl.json5"


def tls_files(tls_dir: str | Path, identity: str) -> dict[str, Path]:
    """Paths of ``identity``'s files in ``tls_dir``: {"ca", "cert", "key"} (may not exist)."""
    root = Path(tls_dir)
    return {
        "ca": root / f"{CA_NAME}.pem",
        "cert": root / f"{identity}.pem",
        "key": root / f"{identity}.key",
    }


def tls_endpoint(endpoint: str) -> str:
    """``tcp/host:port`` -> ``tls/host:port``; a ``tls/`` endpoint is kept; others raise."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or not rest:
        raise ValueError(f"endpoint must be <protocol>/<address>, got {endpoint!r}")
    if proto in ("tcp", "tls"):
        return f"tls/{rest}"
    raise ValueError(f"with TLS an endpoint must be tcp/ or tls/, got {endpoint!r}")


def _configure_tls(cfg: BusConfig, zc: zenoh.Config, put: Callable[[str, Any], None]) -> None:
    assert cfg.tls_dir is not None
    root = Path(cfg.tls_dir).expanduser().resolve()
    if not root.is_dir():
        raise FileNotFoundError(
            f"TLS directory {cfg.tls_dir!r} does not exist (make one with: twin secure init DIR)"
        )
    identity = cfg.identity or ROUTER_IDENTITY
    files = tls_files(root, identity)
    needed = dict(files)
    if cfg.mode == "router":
        needed["acl"] = root / ACL_FILE
    missing = [str(p) for p in needed.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"TLS files missing for {identity!r}: {', '.join(missing)} "
            "(twin secure init DIR --services ... makes them)"
        )
    if files["key"].stat().st_mode & 0o077:
        log.warning("%s is readable by other users: chmod 600 it", files["key"])
    # Only TLS links, in and out: a plain tcp/ endpoint or listener cannot slip in.
    put("transport/link/protocols", ["tls"])
    put("transport/link/tls/root_ca_certificate", str(files["ca"]))
    # Mutual TLS: the router requires a certificate from the CA, a client presents its own.
    put("transport/link/tls/enable_mtls", True)
    put("transport/link/tls/verify_name_on_connect", True)
    if cfg.mode == "router":
        put("transport/link/tls/listen_certificate", str(files["cert"]))
        put("transport/link/tls/listen_private_key", str(files["key"]))
    # A client's certificate; also a router's when it links to another router.
    put("transport/link/tls/connect_certificate", str(files["cert"]))
    put("transport/link/tls/connect_private_key", str(files["key"]))
    if cfg.mode == "router":
        # JSON5 (comments allowed), parsed by Zenoh itself; a broken file fails open() loudly.
        zc.insert_json5("access_control", needed["acl"].read_text())
