"""Idle-connection flood against a running `spmhd serve`, for the numbers in issue 31's
closing note (not part of CI): opens N TCP connections that send nothing, from four
loopback addresses in turn, then asks /healthz five times and prints the server's
resident memory and open descriptors.

    python3 .ci/flood.py HOST PORT N SERVER_PID
"""
import os
import resource
import socket
import sys
import time
import urllib.request

ADDRESSES = 4


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1])
    return -1


def main(host, port, n, pid):
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    held, failed = [], 0
    start = time.monotonic()
    for i in range(n):
        s = socket.socket()
        try:
            s.bind((f"127.0.0.{1 + i % ADDRESSES}", 0))
            s.settimeout(2)
            s.connect((host, port))
            held.append(s)
        except OSError:
            failed += 1
            s.close()
    opened = time.monotonic() - start
    slowest = 0.0
    for _ in range(5):
        t = time.monotonic()
        with urllib.request.urlopen(f"http://{host}:{port}/healthz", timeout=10) as r:
            assert r.status == 200, r.status
        slowest = max(slowest, time.monotonic() - t)
    fds = len(os.listdir(f"/proc/{pid}/fd"))
    print(f"{n} idle connections attempted in {opened:.1f} s ({failed} not connected); "
          f"server: RSS {rss_kib(pid) / 1024:.0f} MiB, {fds} open descriptors; "
          f"/healthz 5 of 5 answered 200, slowest {slowest * 1000:.0f} ms")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))
