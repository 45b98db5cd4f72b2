"""A small seeded UDP proxy that makes a loopback link bad: latency with
jitter, loss, duplication and reordering, each direction on its own.

It sits between a boat and a client. Side A binds `listen_port` (the port
the boat sends to) and answers whoever last sent to it; side B sends what
A receives to `forward_to` (the port the client listens on) from a socket
of its own, and whatever reaches that socket goes back out of A. Each
datagram is one MAVLink frame here, so a lost datagram is a lost message.

    with LossyProxy(listen_port, ("127.0.0.1", client_port),
                    to_client=Impair(loss=0.3), to_boat=Impair(loss=0.3), seed=1) as p:
        ...
    p.stats  # per direction: received, dropped, duplicated, delayed, sent

What happens to a datagram is decided by the seed, the direction, its
content and how many times the same content went that way before: for a
MAVLink frame the system, component, message id and payload (not the
sequence number, which counts the telemetry interleaved with it), for
anything else every byte. So the fate of a mission transfer's messages
does not depend on how the telemetry around them happened to interleave,
and a seed gives the same losses run after run (up to the timing of the
clients' own retries).

Run alone for manual tests: python tests/lossy_proxy.py LISTEN CLIENT_PORT LOSS
"""
import hashlib
import heapq
import random
import selectors
import socket
import sys
import threading
import time
from dataclasses import dataclass


@dataclass
class Impair:
    """How one direction is made bad."""

    loss: float = 0.0  # probability a datagram is dropped
    duplicate: float = 0.0  # probability it is sent twice
    latency_s: float = 0.0  # fixed delay
    jitter_s: float = 0.0  # plus a uniform 0..jitter_s
    reorder: float = 0.0  # probability it is held back a further reorder_s
    reorder_s: float = 0.05


def frame_key(data: bytes) -> bytes:
    """What identifies a datagram's message, whatever its sequence number."""
    if len(data) >= 12 and data[0] == 0xFD:  # MAVLink 2
        return data[5:10] + data[10:10 + data[1]]
    if len(data) >= 8 and data[0] == 0xFE:  # MAVLink 1
        return data[3:6] + data[6:6 + data[1]]
    return data


class Direction:
    def __init__(self, impair: Impair, seed: int):
        self.impair = impair
        self.seed = seed
        self.seen = {}
        self.stats = dict(received=0, dropped=0, duplicated=0, delayed=0, sent=0)

    def delays(self, data: bytes):
        """Delays (s) after which `data`, just received, goes out; empty
        when it is lost."""
        key = frame_key(data)
        n = self.seen.get(key, 0)
        self.seen[key] = n + 1
        digest = hashlib.blake2b(key, digest_size=8,
                                 key=f"{self.seed}:{n}".encode()).digest()
        im, r = self.impair, random.Random(int.from_bytes(digest, "little"))
        self.stats["received"] += 1
        if r.random() < im.loss:
            self.stats["dropped"] += 1
            return []
        copies = 2 if r.random() < im.duplicate else 1
        if copies == 2:
            self.stats["duplicated"] += 1
        out = []
        for _ in range(copies):
            d = im.latency_s + r.random() * im.jitter_s
            if r.random() < im.reorder:
                d += im.reorder_s
                self.stats["delayed"] += 1
            out.append(d)
        return out


class LossyProxy:
    def __init__(self, listen_port, forward_to, to_client=Impair(), to_boat=Impair(), seed=0,
                 host="127.0.0.1"):
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind((host, listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind((host, 0))
        self.forward_to = forward_to
        self.boat_addr = None
        self.down = Direction(to_client, seed * 2 + 1)  # boat -> client
        self.up = Direction(to_boat, seed * 2 + 2)  # client -> boat
        self._queue = []  # (due, n, socket, data, addr)
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def stats(self):
        return {"to_client": dict(self.down.stats), "to_boat": dict(self.up.stats)}

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.a.close()
        self.b.close()

    def _schedule(self, direction, sock, data, addr, now):
        for d in direction.delays(data):
            self._n += 1
            heapq.heappush(self._queue, (now + d, self._n, sock, data, addr, direction))

    def _run(self):
        sel = selectors.DefaultSelector()
        sel.register(self.a, selectors.EVENT_READ)
        sel.register(self.b, selectors.EVENT_READ)
        while not self._stop.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr, direction = heapq.heappop(self._queue)
                if addr is not None:
                    try:
                        sock.sendto(data, addr)
                        direction.stats["sent"] += 1
                    except OSError:
                        pass
            wait = 0.05
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - now))
            for key, _ in sel.select(wait):
                try:
                    data, addr = key.fileobj.recvfrom(65535)
                except OSError:
                    continue
                now = time.monotonic()
                if key.fileobj is self.a:
                    self.boat_addr = addr
                    self._schedule(self.down, self.b, data, self.forward_to, now)
                else:
                    self._schedule(self.up, self.a, data, self.boat_addr, now)
        sel.close()


if __name__ == "__main__":
    listen, client, loss = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    bad = Impair(loss=loss, duplicate=0.05, latency_s=0.01, jitter_s=0.02, reorder=0.05)
    with LossyProxy(listen, ("127.0.0.1", client), bad, bad, seed=1) as p:
        try:
            while True:
                time.sleep(5)
                print(p.stats, flush=True)
        except KeyboardInterrupt:
            pass
