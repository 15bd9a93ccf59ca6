"""The panel's camera: the newest frame, for the page (JPEG) and for recordings (RGB array).

Two kinds of source:

* ``HttpJpegSource``: an arm server's ``GET /camera.jpg`` (the fake arm renders the simulated
  arm there), fetched with the arm's bearer token;
* any camera ``teachbot record --camera`` opens (a device index, a video file, a stream URL),
  through :func:`teachbot.commands.record.open_source`.

One thread grabs frames at ``fps``; readers get the newest one and its ``time.monotonic()``
grab time, never a queued old one.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np


class HttpJpegSource:
    """``GET {url}/camera.jpg?w=W&h=H`` with the arm's token; None when the arm has no camera."""

    def __init__(self, url: str, token: str | None, w: int = 320, h: int = 240):
        import httpx

        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.client = httpx.Client(base_url=url, headers=headers, timeout=2.0)
        self.params = {"w": w, "h": h}
        self.missing = False

    def grab_jpeg(self) -> bytes | None:
        if self.missing:
            return None
        r = self.client.get("/camera.jpg", params=self.params)
        if r.status_code == 404:
            self.missing = True  # this arm serves no camera
            return None
        r.raise_for_status()
        return r.content

    def close(self) -> None:
        self.client.close()


class PanelCamera:
    """Newest frame of a source, grabbed on a thread at ``fps``."""

    def __init__(self, http: HttpJpegSource | None = None, source: Any = None, fps: float = 5.0):
        self.http, self.source, self.fps = http, source, float(fps)
        self._jpeg: bytes | None = None
        self._rgb: np.ndarray | None = None
        self._t = 0.0
        self.error = ""
        self.lock = threading.Lock()
        self._alive = True
        self._thread = threading.Thread(target=self._run, name="panel-camera", daemon=True)

    @property
    def present(self) -> bool:
        return self.source is not None or (self.http is not None and not self.http.missing)

    def start(self) -> PanelCamera:
        if self.source is not None:
            self.source.start()
        self._thread.start()
        return self

    def close(self) -> None:
        self._alive = False
        self._thread.join(3.0)
        if self.source is not None:
            self.source.close()
        if self.http is not None:
            self.http.close()

    def _run(self) -> None:
        import cv2

        period = 1.0 / self.fps
        while self._alive and self.present:
            t0 = time.monotonic()
            try:
                if self.http is not None:
                    jpg = self.http.grab_jpeg()
                    if jpg is not None:
                        with self.lock:
                            self._jpeg, self._rgb, self._t = jpg, None, t0
                else:
                    frame, t = self.source.read_latest(max_age=2.0)
                    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(frame[:, :, ::-1]))
                    with self.lock:
                        self._jpeg, self._rgb, self._t = (bytes(buf) if ok else None), frame, t
                self.error = ""
            except Exception as e:  # noqa: BLE001 - the page shows the error; grabbing goes on
                self.error = f"{type(e).__name__}: {e}"[:200]
            time.sleep(max(0.0, period - (time.monotonic() - t0)))

    def jpeg(self) -> tuple[bytes | None, float]:
        with self.lock:
            return self._jpeg, self._t

    def frame(self, max_age: float = 0.5) -> tuple[np.ndarray | None, float | None]:
        """The newest frame as RGB (decoded once), or (None, None) when none is this fresh."""
        import cv2

        with self.lock:
            jpg, rgb, t = self._jpeg, self._rgb, self._t
        if jpg is None or time.monotonic() - t > max_age:
            return None, None
        if rgb is None:
            bgr = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                return None, None
            rgb = np.ascontiguousarray(bgr[:, :, ::-1])
            with self.lock:
                if self._t == t:
                    self._rgb = rgb
        return rgb, t
