#!/usr/bin/env python3
"""Fault injection on the firmware <-> host link (tests/ci.d/70-firmware-faults.sh).

Relays QEMU's USART2 (a unix socket QEMU serves) to a pseudo-terminal the daemon opens
(its path is written to --pty-link), both ways, and on the way:
  * noise toward the host: after every --noise-every bytes from the firmware, a burst of
    random bytes (some of them 0x00), so frames are cut and candidates rejected;
  * noise toward the firmware: 15 random bytes and a 0x00 every second (the firmware counts
    each as a bad host frame);
  * a stall: from --stall-at bytes for --stall-s seconds it stops reading the firmware
    (a host that stops reading without saying so: QEMU then holds the firmware);
  * a pause: from --pause-at bytes for --pause-s seconds it has paused the link
    (HostMessage::Flow, what RTS/CTS would say), reading on: the firmware's queue drops;
  * a reset: after --reset-at bytes from the firmware, `system_reset` on the QEMU monitor,
    sent from a thread while the relay goes on reading the firmware: a relay that stopped
    reading until the monitor answered could leave QEMU blocked in a write to the link
    and so unable to answer (session 11: the monitor timed out once in CI).
Prints what it did as key=value lines when stopped (SIGTERM).
"""
import argparse
import os
import random
import select
import signal
import socket
import sys
import threading
import time
import tty

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from receiver_feed import connect, link_frame  # noqa: E402

PAUSE = link_frame(bytes([2, 1]))  # HostMessage::Flow { paused: true }
RESUME = link_frame(bytes([2, 0]))


def monitor(path, command):
    s = connect(path)
    s.settimeout(30)
    buf = b""
    while not buf.endswith(b"(qemu) "):
        buf += s.recv(4096)
    s.sendall(command.encode() + b"\n")
    buf = b""
    while b"(qemu) " not in buf:
        buf += s.recv(65536)
    s.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--link-sock", required=True)
    ap.add_argument("--monitor", required=True)
    ap.add_argument("--pty-link", required=True)
    ap.add_argument("--noise-every", type=int, default=20000)
    ap.add_argument("--stall-at", type=int, default=0)
    ap.add_argument("--stall-s", type=float, default=0.0)
    ap.add_argument("--reset-at", type=int, default=0)
    ap.add_argument("--pause-at", type=int, default=0)
    ap.add_argument("--pause-s", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=16)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    link = connect(a.link_sock)
    master, slave = os.openpty()
    tty.setraw(slave)
    os.symlink(os.ttyname(slave), a.pty_link)
    done = {"stop": False}
    signal.signal(signal.SIGTERM, lambda *_: done.update(stop=True))
    from_fw = noise_bytes = noise_bursts = to_fw_noise = 0
    next_noise = a.noise_every
    reset_done = stall_done = False
    reset_thread, reset_errors = None, []
    pause_until = None
    pause_done = False
    last_fw_noise = time.time()
    while not done["stop"]:
        if a.stall_at and not stall_done and from_fw >= a.stall_at:
            stall_done = True
            print(f"stall_from_byte={from_fw} stall_s={a.stall_s}", flush=True)
            end = time.time() + a.stall_s
            while time.time() < end and not done["stop"]:
                time.sleep(0.1)
        if a.pause_at and not pause_done and pause_until is None and from_fw >= a.pause_at:
            link.sendall(PAUSE)
            pause_until = time.time() + a.pause_s
            print(f"paused_at_byte={from_fw} pause_s={a.pause_s}", flush=True)
        if pause_until is not None and time.time() >= pause_until:
            link.sendall(RESUME)
            pause_until, pause_done = None, True
            print(f"resumed_at_byte={from_fw}", flush=True)
        r, _, _ = select.select([link, master], [], [], 0.2)
        if link in r:
            b = link.recv(65536)
            if not b:
                break
            from_fw += len(b)
            out = bytearray(b)
            if from_fw >= next_noise:
                burst = bytes(rng.choice([0, rng.randrange(256)]) for _ in range(rng.randrange(1, 24)))
                out[rng.randrange(len(out) + 1):0] = burst
                noise_bytes += len(burst)
                noise_bursts += 1
                next_noise += a.noise_every
            os.write(master, bytes(out))
            if a.reset_at and not reset_done and from_fw >= a.reset_at:
                reset_done = True

                def reset(at=from_fw):
                    try:
                        monitor(a.monitor, "system_reset")
                        print(f"reset_after_byte={at}", flush=True)
                    except Exception as e:  # reported at the end, and the checks see no restart
                        reset_errors.append(repr(e))

                reset_thread = threading.Thread(target=reset, daemon=True)
                reset_thread.start()
        if master in r:
            try:
                to_fw = os.read(master, 65536)  # the daemon's Hello, forwarded
            except OSError:
                to_fw = b""
            if to_fw:
                link.sendall(to_fw)
        if time.time() - last_fw_noise > 1.0:
            last_fw_noise = time.time()
            # ends in a delimiter, so each burst is one candidate the firmware rejects
            junk = bytes(rng.randrange(1, 256) for _ in range(15)) + b"\x00"
            link.sendall(junk)
            to_fw_noise += len(junk)
    if reset_thread is not None:
        reset_thread.join(timeout=30)
        if reset_thread.is_alive():
            reset_errors.append("the monitor did not answer system_reset in 30 s")
    for e in reset_errors:
        print(f"reset_failed={e}", flush=True)
    print(f"from_firmware_bytes={from_fw} noise_bursts={noise_bursts} noise_bytes={noise_bytes} to_firmware_noise_bytes={to_fw_noise} reset={int(reset_done)} stalled={int(stall_done)} paused={int(pause_done)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
