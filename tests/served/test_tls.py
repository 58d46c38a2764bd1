"""`helixlab serve` over TLS, as a lab deploys it: HTTPS and WSS with a certificate made by the
test, its cookies Secure and HttpOnly; on any address but loopback it will not start in the
clear; a reverse proxy's forwarded headers are believed from the proxy's address alone."""

import asyncio
import json
import ssl

import httpx
import pytest
from websockets.asyncio.client import connect

from tests.console import helixlab
from tests.servers import REALTIME, free_port, start_server, stop_server
from tests.tls import self_signed

pytestmark = REALTIME  # servers on the wall clock

TOKENS = '[[server.tokens]]\ntoken = "operator-token-0123456789"\nrole = "operator"\n'


@pytest.fixture(scope="module")
def certificate(tmp_path_factory):
    return self_signed(tmp_path_factory.mktemp("tls"))


@pytest.fixture(scope="module")
def served(tmp_path_factory, certificate):
    """The supervised server on the wall clock, over HTTPS."""
    port = free_port()
    server = start_server(
        tmp_path_factory.mktemp("data"), port, virtual_time=False, tls=certificate
    )
    yield port
    stop_server(server)


def test_https_with_secure_httponly_cookies_and_no_plain_http(served, certificate):
    trusted = ssl.create_default_context(cafile=str(certificate[0]))
    with httpx.Client(base_url=f"https://127.0.0.1:{served}/api/v1", verify=trusted) as api:
        assert api.get("/state").status_code == 200
        taken = api.post("/lock", json={"holder": "tls test"})
        assert taken.status_code == 200
        cookie = taken.headers["set-cookie"].lower()
        assert "helixlab_lock=" in cookie
        assert "secure" in cookie
        assert "httponly" in cookie
        assert "samesite=strict" in cookie
        api.request("DELETE", "/lock")
    with pytest.raises(httpx.TransportError):  # the same port does not answer in the clear
        httpx.get(f"http://127.0.0.1:{served}/api/v1/state", timeout=5)


def test_telemetry_over_wss(served, certificate):
    cert, _ = certificate
    context = ssl.create_default_context(cafile=str(cert))

    async def first_message() -> dict:
        url = f"wss://127.0.0.1:{served}/api/v1/ws/telemetry"
        async with connect(url, ssl=context, open_timeout=20) as socket:
            return json.loads(await asyncio.wait_for(socket.recv(), 20))

    message = asyncio.run(first_message())
    assert message["type"] in ("telemetry", "event")


def test_a_non_loopback_address_needs_tls_and_a_proxy_a_loopback_api(tmp_path, certificate):
    config = tmp_path / "rig.toml"
    config.write_text(TOKENS)
    args = ["serve", "--config", str(config), "--host", "10.255.255.1", "--port", "8443"]
    refused = helixlab(*args, "--data-dir", str(tmp_path / "data"))
    assert refused.returncode == 2
    assert "in the clear" in refused.stderr
    half = helixlab(*args, "--tls-cert", str(certificate[0]), "--data-dir", str(tmp_path))
    assert half.returncode == 2
    assert "both --tls-cert and --tls-key" in half.stderr
    config.write_text(TOKENS + '[server]\ntrusted_proxy = "10.255.255.2"\n')
    proxied = helixlab(*args, "--data-dir", str(tmp_path / "data"))
    # behind a proxy, in the clear on loopback only: every interface would be readable
    assert proxied.returncode == 2
    assert "in the clear behind [server] trusted_proxy" in proxied.stderr
    assert "loopback only" in proxied.stderr
    config.write_text(TOKENS + '[server]\ntrusted_proxy = "0.0.0.0/0"\n')
    everyone = helixlab(*args, "--data-dir", str(tmp_path / "data"))
    assert everyone.returncode == 2
    assert "'0.0.0.0/0' is every address" in everyone.stderr


def test_bad_tls_files_are_said_before_anything_starts(tmp_path, certificate):
    cert, key = certificate
    not_a_key = tmp_path / "not-a-key.pem"
    not_a_key.write_bytes(cert.read_bytes())
    not_a_key.chmod(0o600)
    done = helixlab(
        "serve", "--tls-cert", str(key), "--tls-key", str(not_a_key), "--data-dir", str(tmp_path)
    )
    assert done.returncode == 2
    assert "cannot load the certificate" in done.stderr
    open_key = tmp_path / "open-key.pem"
    open_key.write_bytes(key.read_bytes())
    open_key.chmod(0o644)
    done = helixlab(
        "serve", "--tls-cert", str(cert), "--tls-key", str(open_key), "--data-dir", str(tmp_path)
    )
    assert done.returncode == 2
    assert f"is open to every user (mode 644): chmod 600 {open_key}" in done.stderr
    done = helixlab(
        "serve", "--tls-cert", str(tmp_path / "no.pem"), "--tls-key", str(key),
        "--data-dir", str(tmp_path),
    )  # fmt: skip
    assert done.returncode == 2
    assert "no such file" in done.stderr


@pytest.mark.parametrize(
    ("proxy", "believed"), [("127.0.0.1", True), ("10.9.9.9", False), ("", False)]
)
def test_forwarded_headers_are_believed_from_the_trusted_proxy_alone(tmp_path, proxy, believed):
    """Behind a proxy that terminates TLS, the proxy says the client came over HTTPS: then the
    cookies are Secure. Said by anyone else, it is ignored."""
    config = tmp_path / "rig.toml"
    config.write_text(f'[server]\ntrusted_proxy = "{proxy}"\n' if proxy else "")
    port = free_port()
    server = start_server(tmp_path / "data", port, config=config, supervised=False)
    try:
        forwarded = {"X-Forwarded-Proto": "https", "X-Forwarded-For": "192.0.2.7"}
        taken = httpx.post(f"http://127.0.0.1:{port}/api/v1/lock", headers=forwarded, timeout=15)
        assert taken.status_code == 200
        assert ("secure" in taken.headers["set-cookie"].lower()) == believed
    finally:
        stop_server(server)
