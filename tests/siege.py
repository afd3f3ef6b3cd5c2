"""Attacks on a real server, for the siege tests (issue 23): raw sockets on loopback, every read
and the whole attack bounded in time, and the server's memory read from /proc."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from urllib.parse import urlsplit


def memory_mb(pid: int) -> tuple[float, float]:
    """(resident now, peak resident) of process ``pid``, in MB (VmRSS, VmHWM)."""
    fields: dict[str, float] = {}
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            name, _, value = line.partition(":")
            if name in ("VmRSS", "VmHWM"):
                fields[name] = int(value.split()[0]) / 1024
    return fields["VmRSS"], fields["VmHWM"]


def address(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    assert parts.hostname is not None and parts.port is not None
    return parts.hostname, parts.port


def connect(url: str, timeout_s: float = 10.0) -> socket.socket:
    sock = socket.create_connection(address(url), timeout=timeout_s)
    sock.settimeout(timeout_s)
    return sock


@contextmanager
def connections(url: str, count: int, timeout_s: float = 10.0) -> Iterator[list[socket.socket]]:
    """``count`` open connections, closed afterwards."""
    socks: list[socket.socket] = []
    try:
        for _ in range(count):
            socks.append(connect(url, timeout_s))
        yield socks
    finally:
        for sock in socks:
            sock.close()


def read_answer(sock: socket.socket, deadline_s: float = 10.0) -> tuple[int, dict[str, str], bytes]:
    """(status, headers, body) of the one response on ``sock`` (read until the server closes it
    or the body is whole); status 0 if the connection was closed without an answer."""
    data = b""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        try:
            chunk = sock.recv(65536)
        except (ConnectionResetError, BrokenPipeError):
            break
        except TimeoutError:
            break
        if not chunk:
            break
        data += chunk
        head, sep, body = data.partition(b"\r\n\r\n")
        if sep:
            headers = _headers(head)
            length = headers.get("content-length")
            if length is not None and len(body) >= int(length):
                break
    head, _, body = data.partition(b"\r\n\r\n")
    if not head:
        return 0, {}, b""
    return int(head.split(b" ", 2)[1]), _headers(head), body


def _headers(head: bytes) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        out[name.decode("latin-1").strip().lower()] = value.decode("latin-1").strip()
    return out


def send_quietly(sock: socket.socket, data: bytes) -> bool:
    """Send ``data``; False if the server had already closed the connection."""
    try:
        sock.sendall(data)
        return True
    except (BrokenPipeError, ConnectionResetError, TimeoutError):
        return False
