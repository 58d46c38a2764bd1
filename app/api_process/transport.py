"""How the API is reached: over TLS of its own, behind a TLS-terminating reverse proxy, or in
the clear on loopback only.

Tokens and the lock's cookie cross the network with every request, so on any address but
loopback the server starts only with a certificate and key of its own (HTTPS and WSS), or with
`[server] trusted_proxy` naming the address of a reverse proxy that terminates TLS in front of
it (Caddy, nginx) on this machine — then the API listens on loopback only, and only from the
proxy's address are its X-Forwarded-For and X-Forwarded-Proto headers believed (the client's
address, and that it came over HTTPS); from anyone else they are ignored. A certificate that
cannot be loaded is said before anything starts.
"""

from __future__ import annotations

import ipaddress
import os
import ssl
from pathlib import Path
from typing import Any

from app.config import RigConfig, ServerConfig


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def with_tls(config: RigConfig, cert: Path | None, key: Path | None) -> RigConfig:
    """The configuration with the certificate and key given on the command line, if any."""
    if cert is None and key is None:
        return config
    if cert is None or key is None:
        raise ValueError("TLS needs both --tls-cert and --tls-key")
    server = config.server.model_copy(update={"tls_certfile": cert, "tls_keyfile": key})
    return config.model_copy(update={"server": server})


def check_transport(server: ServerConfig, host: str) -> str:
    """How the API will be reached on `host`, in words; ValueError where it must not start."""
    cert, key = server.tls_certfile, server.tls_keyfile
    if (cert is None) != (key is None):
        raise ValueError("TLS needs both a certificate and its key (--tls-cert and --tls-key)")
    if cert is not None and key is not None:
        _load(cert, key)
        return f"HTTPS and WSS with {cert}"
    if server.trusted_proxy:
        if not is_loopback(host):  # the proxy on this machine: nothing else reaches it in clear
            raise ValueError(
                f"refusing to serve on {host} in the clear behind [server] trusted_proxy: "
                "behind a proxy the API listens on loopback only (--host 127.0.0.1, the "
                "default), where the proxy on this machine reaches it"
            )
        return f"HTTP on loopback, behind the TLS-terminating proxy at {server.trusted_proxy}"
    if not is_loopback(host):
        raise ValueError(
            f"refusing to serve on {host} in the clear: tokens and the lock would cross the "
            "network readable; give --tls-cert and --tls-key (or [server] tls_certfile and "
            "tls_keyfile), or set [server] trusted_proxy to the address of a reverse proxy that "
            "terminates TLS in front of it"
        )
    return "HTTP on loopback"


def _load(cert: Path, key: Path) -> None:
    _private(key)
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        context.load_cert_chain(cert, key)
    except FileNotFoundError as error:
        raise ValueError(f"cannot read the TLS files: {error.filename}: no such file") from None
    except (ssl.SSLError, OSError) as error:
        raise ValueError(
            f"cannot load the certificate {cert} with the key {key}: {error}"
        ) from None


def _private(key: Path) -> None:
    """The key readable by nobody but its owner's group, and owned by this user or root (a
    key that anyone can read is no key: refused, saying how to fix it)."""
    try:
        found = key.stat()
    except FileNotFoundError:
        raise ValueError(f"cannot read the TLS files: {key}: no such file") from None
    if found.st_mode & 0o007:
        raise ValueError(
            f"the TLS key {key} is open to every user (mode {found.st_mode & 0o777:o}): "
            f"chmod 600 {key}"
        )
    if found.st_uid not in (os.getuid(), 0):
        raise ValueError(f"the TLS key {key} belongs to another user (uid {found.st_uid})")


def uvicorn_transport(server: ServerConfig) -> dict[str, Any]:
    """uvicorn's settings for it: the certificate and key, and whose forwarded headers to
    believe (nobody's without a trusted proxy: uvicorn's default believes 127.0.0.1's)."""
    settings: dict[str, Any] = {
        "proxy_headers": bool(server.trusted_proxy),
        "forwarded_allow_ips": server.trusted_proxy or "",
    }
    if server.tls_certfile is not None and server.tls_keyfile is not None:
        settings |= {
            "ssl_certfile": str(server.tls_certfile),
            "ssl_keyfile": str(server.tls_keyfile),
        }
    return settings
