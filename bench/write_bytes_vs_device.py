#!/usr/bin/env python3
"""Does a thread's `write_bytes` say what the card receives? (issue 13, README "Card wear")

`write_bytes` in /proc/<pid>/task/<tid>/io is counted when a page-cache folio turns dirty,
by the folio's whole size. Where the kernel caches file data in large folios (this
machine's 6.18 does for ext4: up to 128 KiB, from readahead), a 1 KiB write into a file
that was read counts the whole folio, while writeback sends only the dirty 4 KiB blocks
to the device. This writes 2,000 random 1 KiB blocks into a 256 MiB file twice: once into
pages not cached (dropped with POSIX_FADV_DONTNEED), once after reading the file through
(readahead), and gives per write what `write_bytes` counted and what the block device
under DIR received after fsync (its /sys/dev/block/MAJ:MIN/stat: the whole device's, so
run it on a filesystem nothing else writes, such as a loop-mounted image).

    python3 bench/write_bytes_vs_device.py DIR
"""
import json
import os
import random
import sys

SIZE = 256 << 20
WRITES = 2000


def write_bytes():
    with open("/proc/thread-self/io") as f:
        fields = dict(line.split(":") for line in f)
    return int(fields["write_bytes"]) - int(fields["cancelled_write_bytes"])


def device_bytes(stat_path):
    with open(stat_path) as f:
        return int(f.read().split()[6]) * 512


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    d = sys.argv[1]
    st = os.stat(d)
    stat_path = f"/sys/dev/block/{os.major(st.st_dev)}:{os.minor(st.st_dev)}/stat"
    if not os.path.exists(stat_path):
        sys.exit(f"no block device under {d} ({stat_path})")
    path = os.path.join(d, "write-bytes-probe.bin")
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        block = os.urandom(1 << 20)
        for _ in range(SIZE >> 20):
            os.write(fd, block)
        os.fsync(fd)
        result = {"kernel": os.uname().release, "device": stat_path, "writes": WRITES, "write_size": 1024}
        rng = random.Random(1)
        for mode in ("not_cached", "read_first"):
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
            if mode == "read_first":
                os.lseek(fd, 0, os.SEEK_SET)
                while os.read(fd, 1 << 20):
                    pass
            w0, d0 = write_bytes(), device_bytes(stat_path)
            for _ in range(WRITES):
                os.pwrite(fd, b"x" * 1024, rng.randrange(SIZE >> 10) << 10)
            w1 = write_bytes()
            os.fsync(fd)
            d1 = device_bytes(stat_path)
            result[mode] = {"write_bytes_per_write": (w1 - w0) / WRITES, "device_bytes_per_write": (d1 - d0) / WRITES}
        print(json.dumps(result))
    finally:
        os.close(fd)
        os.remove(path)


if __name__ == "__main__":
    main()
