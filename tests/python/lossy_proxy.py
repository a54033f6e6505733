"""A seeded UDP impairment proxy between a vehicle and a ground station.

    proxy = LossyProxy(gcs_port=P, seed=3).start()   # the GCS listens on udpin P
    vehicle ... --gcs udpout:127.0.0.1:{proxy.vehicle_port}
    ...
    proxy.stop(); print(proxy.stats)

The vehicle sends to `vehicle_port`; the proxy forwards each datagram to the GCS at
127.0.0.1:gcs_port from its own GCS-side socket, and what the GCS sends back to that socket
goes to the vehicle (the address its datagrams came from). Each direction, independently,
with its own random stream seeded from `seed`:

- loss: a datagram is dropped with probability `loss` (default 0.20);
- duplicates: a datagram that goes through is sent twice with probability `dup` (0.05);
- reordering: a datagram is held back `reorder_ms` (a uniform 5-40 ms) with probability
  `reorder` (0.10), so datagrams sent after it overtake it (a duplicate is held on its
  own draw, so the two copies may also arrive apart).

The decisions are drawn per datagram in arrival order, so the same seed gives the same
impairment of the same traffic; the traffic itself depends on timing, so runs with one
seed are alike, not identical. Only the standard library is used.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    delayed: int = 0
    sent: int = 0


@dataclass
class ProxyStats:
    up: DirectionStats = field(default_factory=DirectionStats)  # GCS -> vehicle
    down: DirectionStats = field(default_factory=DirectionStats)  # vehicle -> GCS

    def __str__(self) -> str:
        def one(d: DirectionStats) -> str:
            return f"{d.received} in, {d.dropped} dropped, {d.duplicated} duplicated, {d.delayed} delayed, {d.sent} out"

        return f"up (GCS->vehicle): {one(self.up)}; down (vehicle->GCS): {one(self.down)}"


class _Impairment:
    def __init__(self, rng: random.Random, loss: float, dup: float, reorder: float, stats: DirectionStats):
        self.rng = rng
        self.loss = loss
        self.dup = dup
        self.reorder = reorder
        self.stats = stats

    def delays_s(self) -> list[float]:
        """The delays of the copies to send of one datagram (empty: dropped)."""
        self.stats.received += 1
        if self.rng.random() < self.loss:
            self.stats.dropped += 1
            return []
        copies = 2 if self.rng.random() < self.dup else 1
        if copies == 2:
            self.stats.duplicated += 1
        out = []
        for _ in range(copies):
            if self.rng.random() < self.reorder:
                self.stats.delayed += 1
                out.append(self.rng.uniform(0.005, 0.040))
            else:
                out.append(0.0)
        return out


class LossyProxy:
    def __init__(
        self,
        gcs_port: int,
        seed: int,
        loss: float = 0.20,
        dup: float = 0.05,
        reorder: float = 0.10,
        host: str = "127.0.0.1",
    ):
        self.gcs_addr = (host, gcs_port)
        self.stats = ProxyStats()
        self._down = _Impairment(random.Random(seed * 2 + 1), loss, dup, reorder, self.stats.down)
        self._up = _Impairment(random.Random(seed * 2 + 2), loss, dup, reorder, self.stats.up)
        self._vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vside.bind((host, 0))
        self._gside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gside.bind((host, 0))
        self.vehicle_port = self._vside.getsockname()[1]
        self._vehicle_addr = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        # (due time, sequence, socket, bytes, address, stats)
        self._queue: list = []
        self._seq = 0

    def start(self) -> "LossyProxy":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self._vside.close()
        self._gside.close()

    def _schedule(self, now: float, imp: _Impairment, sock, data: bytes, addr) -> None:
        for d in imp.delays_s():
            self._seq += 1
            heapq.heappush(self._queue, (now + d, self._seq, sock, data, addr, imp.stats))

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr, stats = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, addr)
                    stats.sent += 1
                except OSError:
                    pass
            timeout = 0.05
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select([self._vside, self._gside], [], [], timeout)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self._vside:
                    self._vehicle_addr = addr
                    self._schedule(now, self._down, self._gside, data, self.gcs_addr)
                elif self._vehicle_addr is not None:
                    self._schedule(now, self._up, self._vside, data, self._vehicle_addr)
