"""A Python client of the helixlab server, for scripted campaigns and downloads.

    from app.client import Client
    with Client("http://127.0.0.1:8000", token="…") as lab:
        campaign_id = lab.submit_campaign(load_campaign(Path("sweep.toml")))
        record = lab.wait_for_campaign(campaign_id)

Errors from the server (a refusal, a bad campaign, a missing token) raise `ClientError` with
its status code and what the server said.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import httpx

from app.campaigns.spec import Campaign

FINISHED = ("completed", "failed", "aborted", "interrupted")


class ClientError(ValueError):
    def __init__(self, message: str, status_code: int | None = None) -> None:
        super().__init__(message)
        self.status_code = status_code


class Client:
    def __init__(self, server_url: str, token: str | None = None, timeout_s: float = 30.0) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.server_url = server_url.rstrip("/")
        self._http = httpx.Client(
            base_url=self.server_url + "/api/v1", headers=headers, timeout=timeout_s
        )
        self._lock_key: str | None = None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def _call(self, method: str, path: str, **kwargs: Any) -> Any:
        try:
            reply = self._http.request(method, path, **kwargs)
        except httpx.TransportError as error:
            raise ClientError(f"cannot reach {self.server_url}: {error}") from None
        if reply.is_error:
            try:
                detail = reply.json().get("detail", reply.text)
            except ValueError:
                detail = reply.text
            raise ClientError(f"{method} {path}: {reply.status_code} {detail}", reply.status_code)
        return reply.json() if reply.content else None

    # --- reading ------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        result: dict[str, Any] = self._call("GET", "/state")
        return result

    def runs(self) -> list[dict[str, Any]]:
        result: list[dict[str, Any]] = self._call("GET", "/runs")
        return result

    def download(self, run_id: str, name: str, destination: Path) -> Path:
        """One of a run's files (`telemetry.csv`, `video/segment-00000.avi`, …) to a path."""
        with self._http.stream("GET", f"/runs/{run_id}/files/{name}") as reply:
            if reply.is_error:
                raise ClientError(f"run {run_id} has no file {name}", reply.status_code)
            with destination.open("wb") as out:
                for chunk in reply.iter_bytes():
                    out.write(chunk)
        return destination

    # --- campaigns ----------------------------------------------------------------------------

    def submit_campaign(self, campaign: Campaign) -> str:
        """Queue a campaign (a control call: this client must hold the lock)."""
        body = campaign.model_dump(mode="json")
        reply = self._call("POST", "/campaigns", json=body, headers=self._lock_headers())
        return str(reply["id"])

    def campaign(self, campaign_id: str) -> dict[str, Any]:
        result: dict[str, Any] = self._call("GET", f"/campaigns/{campaign_id}")
        return result

    def wait_for_campaign(
        self,
        campaign_id: str,
        progress: Callable[[dict[str, Any]], None] | None = None,
        poll_s: float = 0.5,
    ) -> dict[str, Any]:
        """Poll until the campaign has finished; `progress` sees each record on the way."""
        while True:
            record = self.campaign(campaign_id)
            if progress is not None:
                progress(record)
            if record["status"] in FINISHED:
                return record
            time.sleep(poll_s)

    def campaign_action(self, campaign_id: str, action: str) -> None:
        self._call("POST", f"/campaigns/{campaign_id}/{action}", headers=self._lock_headers())

    # --- control ------------------------------------------------------------------------------

    def take_lock(self, force: bool = False, holder: str = "python client") -> None:
        reply = self._call("POST", "/lock", json={"force": force, "holder": holder})
        self._lock_key = str(reply["key"])

    def release_lock(self) -> None:
        if self._lock_key is not None:
            self._call("DELETE", "/lock", headers=self._lock_headers())
            self._lock_key = None

    def _lock_headers(self) -> dict[str, str]:
        return {"X-Helixlab-Lock": self._lock_key} if self._lock_key else {}

    def control(self, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        """A control call (`/initialize`, `/start`, …) with the lock this client holds."""
        result: dict[str, Any] = self._call("POST", path, json=body, headers=self._lock_headers())
        return result
