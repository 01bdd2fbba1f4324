"""Round trip of a UDP datagram on loopback between two processes, each pinned to a CPU.

The control for docs/hardware.md's cross-CPU observation: an echo server pinned to one CPU,
a client pinned to another, both polling non-blocking sockets with 0.2 ms sleeps (as the
Pamy2 driver and emulator do), one datagram every 2 ms for 4 s; prints the largest round
trip. Run (optionally under `chrt -f 80` for SCHED_FIFO):

    python3 scripts/bench/udp_pingpong.py --server-cpu 1 --client-cpu 0
"""

import argparse
import os
import socket
import time


def serve(port: int, seconds: float) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setblocking(False)
    s.bind(("127.0.0.1", port))
    end = time.time() + seconds
    while time.time() < end:
        try:
            d, a = s.recvfrom(100)
            s.sendto(d, a)
        except BlockingIOError:
            time.sleep(0.0002)


def ping(port: int, seconds: float) -> tuple[int, float, int]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setblocking(False)
    s.bind(("127.0.0.1", 0))
    worst, n, lost = 0.0, 0, 0
    end = time.time() + seconds
    while time.time() < end:
        t = time.perf_counter()
        s.sendto(b"x", ("127.0.0.1", port))
        while True:
            try:
                s.recvfrom(100)
                break
            except BlockingIOError:
                time.sleep(0.0002)
                if time.perf_counter() - t > 1.0:
                    lost += 1
                    break
        worst = max(worst, time.perf_counter() - t)
        n += 1
        time.sleep(0.002)
    return n, worst, lost


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server-cpu", type=int, default=1)
    ap.add_argument("--client-cpu", type=int, default=0)
    ap.add_argument("--port", type=int, default=47111)
    ap.add_argument("--seconds", type=float, default=4.0)
    a = ap.parse_args()
    pid = os.fork()
    if pid == 0:
        os.sched_setaffinity(0, {a.server_cpu})
        serve(a.port, a.seconds + 1.5)
        os._exit(0)
    os.sched_setaffinity(0, {a.client_cpu})
    time.sleep(0.5)
    n, worst, lost = ping(a.port, a.seconds)
    os.waitpid(pid, 0)
    print(f"server CPU {a.server_cpu}, client CPU {a.client_cpu}: {n} round trips, "
          f"max {worst * 1e3:.2f} ms, {lost} lost")


if __name__ == "__main__":
    main()
