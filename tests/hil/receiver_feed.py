#!/usr/bin/env python3
"""Host side of the receiver firmware HIL (tests/ci.d/60-firmware-receiver.sh).

Connects to the two unix sockets QEMU serves for the firmware's USARTs (USART1: the Beast
input, USART2: the link), writes the capture to the first, records every byte of the link
to a file, and every 2 s runs the check command on what it has; exits 0 when the check
passes, 1 when the timeout passes first (printing the check's last output).
"""
import argparse
import socket
import struct
import zlib
import subprocess
import sys
import threading
import time


def connect(path, timeout=20.0):
    end = time.time() + timeout
    while True:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.connect(path)
            return s
        except OSError:
            s.close()
            if time.time() > end:
                raise
            time.sleep(0.1)


def cobs(data):
    """COBS (Cheshire and Baker 1999), as docs/link.md frames the payload."""
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block = bytearray()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


LINK_VERSION = 2


def link_frame(message):
    """One link frame (docs/link.md): 0x00, COBS(version, message, CRC-32 LE), 0x00."""
    payload = bytes([LINK_VERSION]) + message
    payload += struct.pack("<I", zlib.crc32(payload))
    return b"\x00" + cobs(payload) + b"\x00"


HELLO = link_frame(bytes([0]))  # HostMessage::Hello: variant 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--beast-sock", required=True)
    ap.add_argument("--link-sock", required=True)
    ap.add_argument("--capture", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("check", nargs=argparse.REMAINDER, help="command run on the output so far")
    a = ap.parse_args()
    if a.check[:1] == ["--"]:
        a.check = a.check[1:]
    beast = connect(a.beast_sock)
    link = connect(a.link_sock)
    capture = open(a.capture, "rb").read()
    out = open(a.out, "wb")
    lock = threading.Lock()

    def reader():
        while True:
            try:
                b = link.recv(65536)
            except OSError:
                return
            if not b:
                return
            with lock:
                out.write(b)
                out.flush()

    threading.Thread(target=reader, daemon=True).start()
    # QEMU dropped what the firmware sent before we connected: ask for Boot again, and
    # start the receiver input once it came (so the link record starts with it)
    link.sendall(HELLO)
    t = time.time()
    while time.time() - t < 20:
        with lock:
            if out.tell() > 0:
                break
        time.sleep(0.05)
    beast.sendall(capture)
    start = time.time()
    last = ""
    while time.time() - start < a.timeout:
        time.sleep(2)
        with lock:
            out.flush()
        r = subprocess.run(a.check, capture_output=True, text=True)
        last = r.stdout + r.stderr
        if r.returncode == 0:
            print(last, end="")
            print(f"receiver_feed: checked after {time.time() - start:.0f} s")
            return 0
    print(last, end="")
    print(f"receiver_feed: no passing check within {a.timeout:.0f} s", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
