"""Loopback sockets: a free 127.x.y.z for the controller's fixed ports, and a close that does
not mind a peer already gone."""

from __future__ import annotations

import socket

import numpy as np


def close(sock):
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


def free_loopback_host(ports=(30004, 29999, 30003), tries: int = 64) -> str:
    """A 127.x.y.z address whose controller ports are all free (ur-rtde's ports are fixed)."""
    rng = np.random.default_rng()
    for _ in range(tries):
        host = f"127.{rng.integers(1, 255)}.{rng.integers(0, 255)}.{rng.integers(1, 255)}"
        try:
            for p in ports:
                with socket.socket() as s:
                    s.bind((host, p))
            return host
        except OSError:
            continue
    raise RuntimeError(f"no free loopback address for ports {ports} after {tries} tries")
