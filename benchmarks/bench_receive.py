"""What an agent pays per message received: MAVLink from its autopilot, peer states from Zenoh.

    .venv/bin/python -m benchmarks.bench_receive mavlink [--seconds 20] [--speedup 20]
    .venv/bin/python -m benchmarks.bench_receive backlog [--stall 10] [--speedup 20]
    .venv/bin/python -m benchmarks.bench_receive zenoh [--seconds 20] [--agents 8] [--peers 32]
    .venv/bin/python -m benchmarks.bench_receive inbox [--states 1000] [--gap-ms 2]

``mavlink``: one SITL (``swarm-sitl``) streams an agent's telemetry at ``--speedup`` times real
time; the same link reads it for ``--seconds`` with pymavlink's ``recv_match`` (each message's
bytes read in turn, then posted into pymavlink's tables) and for as long with
``AutopilotLink.read_messages`` (everything waiting in one read, parsed in one pass), each
waiting on the socket as the agent's loop does. The figure is the reading thread's CPU per
message, and the ratio of the two measured in the same run.

``backlog``: the same SITL and link, left unread for ``--stall`` seconds (an agent frozen, or
starved of its core), then the backlog drained: by the agent's ``poll`` until nothing is
waiting, and after a second stall by pymavlink's ``recv_match`` until it returns nothing. The
figures are the bytes waiting, the peak of Python's memory over the drain (``tracemalloc``, a
pass of its own) and the thread's CPU to drain it (another stall, without tracing), with ours
as a ratio of pymavlink's.

``zenoh``: a child process publishes the states of ``--peers`` vehicles at 20 Hz each; this
process holds ``--agents`` peer links, each drained every 50 ms as an agent's tick drains it,
first each on a Zenoh session of its own (one agent per process, K processes' worth of
sessions), then all on one shared session, each with its own subscription, then all on one
shared session through one ``SharedIntake`` drained before each round of polls (what
``--agents-per-process K`` runs). The figure is this process's CPU (every thread, Zenoh's
included) per state delivered, as a ratio of the first layout's.

``inbox``: what a state waiting in an agent's inbox (a subscriber's ``RingChannel`` of
``DEFAULT_INBOX_SIZE``, as ``PeerLink`` declares it) keeps alive. One session publishes
``--states`` states, ``--gap-ms`` apart, to another in this process over loopback TCP, which
leaves them waiting; the figure is glibc's memory in use (``mallinfo2``) per state waiting, with
Zenoh's batch size as it comes and at 4,096 bytes, as a ratio of the two.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import select
import socket
import subprocess
import sys
import threading
import time

from sim_bridge.sitl.launch import FREE_LOOPBACK_ENDPOINT, command, read_ready_lines
from swarm_agent.config.zenoh_settings import ZenohSettings
from swarm_agent.messages import PeerState, alive_key, encode_peer_state, state_key
from swarm_agent.transport.peers import PeerLink, SharedIntake, open_session

SWARM = "bench"


def _cpu_s() -> float:
    """This process's CPU seconds, every thread."""
    t = os.times()
    return t.user + t.system


def _sitl(speedup: float) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(command(["--speedup", str(speedup), "--endpoint", FREE_LOOPBACK_ENDPOINT]),
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.strip()) for line in proc.stdout], daemon=True).start()
    endpoints = read_ready_lines(lines, proc, 1)
    if not endpoints:
        proc.kill()
        raise SystemExit("the SITL did not start")
    return proc, "tcp:" + next(iter(endpoints.values())).split(":", 1)[1]


def _read_for(seconds: float, sock, read) -> tuple[int, float]:
    """(messages, thread CPU s) reading with ``read()`` whenever ``sock`` is readable."""
    count, cpu0, end = 0, time.thread_time(), time.monotonic() + seconds
    while time.monotonic() < end:
        if select.select([sock], [], [], 0.05)[0]:
            count += read()
    return count, time.thread_time() - cpu0


@contextlib.contextmanager
def _streaming_link(speedup: float):
    """An agent's link to one SITL at ``speedup``, its telemetry streams requested."""
    from swarm_agent.autopilots.arduplane import ArduPlane
    from swarm_agent.core.frames import CMAC
    from swarm_agent.transport.mavlink_link import AutopilotSettings

    proc, url = _sitl(speedup)
    try:
        link = ArduPlane(AutopilotSettings(url=url, system_id=1), CMAC)
        link.open()
        link.wait_heartbeat(10.0)
        link.request_streams()
        yield link
        link.close()
    finally:
        proc.kill()
        proc.wait()


def bench_mavlink(seconds: float, speedup: float) -> None:
    with _streaming_link(speedup) as link:
        def pymavlink_each() -> int:
            n = 0
            while link.conn.recv_match(blocking=False) is not None:
                n += 1
            return n

        def read_all() -> int:
            return sum(1 for _ in link.read_messages(0.0))

        results = {}
        for name, read in (("pymavlink recv_match", pymavlink_each), ("read_messages", read_all)):
            read()  # what queued up meanwhile
            results[name] = _read_for(seconds, link.selectable(), read)
    print(f"MAVLink from one SITL at x{speedup:g}, {seconds:g} s each")
    _table("reader", "messages", "message", results, seconds)


def _waiting_bytes(sock) -> int:
    """Bytes in the socket's receive queue (FIONREAD)."""
    import array
    import fcntl
    import termios

    count = array.array("i", [0])
    fcntl.ioctl(sock, termios.FIONREAD, count)
    return count[0]


def bench_backlog(stall_s: float, speedup: float) -> None:
    import tracemalloc

    with _streaming_link(speedup) as link:
        sock = link.selectable()

        def ours() -> None:
            while _waiting_bytes(sock):
                link.poll(0.0)

        def pymavlink_each() -> None:
            while link.conn.recv_match(blocking=False) is not None:
                pass

        def stalled(drain, traced: bool) -> tuple[int, float]:
            """(bytes waiting after the stall, peak MiB traced or CPU s of the drain)."""
            drain()
            time.sleep(stall_s)  # the stall itself: nothing reads
            waiting = _waiting_bytes(sock)
            if traced:
                tracemalloc.start()
                drain()
                peak = tracemalloc.get_traced_memory()[1] / 2**20
                tracemalloc.stop()
                return waiting, peak
            cpu0 = time.thread_time()
            drain()
            return waiting, time.thread_time() - cpu0

        results = {}
        for name, drain in (("pymavlink recv_match", pymavlink_each), ("poll", ours)):
            waiting, peak = stalled(drain, traced=True)
            waiting_cpu, cpu = stalled(drain, traced=False)
            results[name] = (waiting, peak, waiting_cpu, cpu)
    print(f"MAVLink from one SITL at x{speedup:g}, drained after {stall_s:g} s unread")
    print(f"{'reader':<22} {'waiting MB':>10} {'peak MiB':>9} {'waiting MB':>10} {'CPU s':>6} {'CPU s/MB':>8}")
    per = {}
    for name, (waiting, peak, waiting_cpu, cpu) in results.items():
        per[name] = (peak, cpu / max(waiting_cpu / 1e6, 1e-9))
        print(f"{name:<22} {waiting / 1e6:>10.2f} {peak:>9.1f} {waiting_cpu / 1e6:>10.2f} {cpu:>6.2f} "
              f"{per[name][1]:>8.2f}")
    first, second = results
    print(f"{second} takes {per[second][0] / max(per[first][0], 1e-9):.2f} of {first}'s peak memory "
          f"and {per[second][1] / per[first][1]:.2f} of its CPU per MB")


def publisher(port: int, peers: int, seconds: float) -> None:
    """States of vehicles 101.. at 20 Hz each for ``seconds``, under the liveliness token of 100."""
    session = open_session(ZenohSettings(listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        token = session.liveliness().declare_token(alive_key(SWARM, 100))
        pubs = [session.declare_publisher(state_key(SWARM, 101 + k)) for k in range(peers)]
        seq, period, next_t = 0, 1.0 / 20.0, time.monotonic()
        end = next_t + seconds
        while time.monotonic() < end:
            seq += 1
            for k, pub in enumerate(pubs):
                pub.put(encode_peer_state(PeerState(101 + k, seq, 1000.0 + seq / 20.0, (k * 50.0, 0.0),
                                                    (k * 50.0, 1.0), 0.0, 12.0)))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        token.undeclare()
    finally:
        session.close()


def _drain_for(links: list[PeerLink], seconds: float, intake: SharedIntake | None = None) -> tuple[int, float]:
    delivered, cpu0, end = 0, _cpu_s(), time.monotonic() + seconds
    while time.monotonic() < end:
        if intake is not None:
            intake.drain()
        for link in links:
            delivered += len(link.poll())
        time.sleep(0.05)
    return delivered, _cpu_s() - cpu0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_zenoh(seconds: float, agents: int, peers: int) -> None:
    port = _free_port()
    endpoint = [f"tcp/127.0.0.1:{port}"]
    results = {}
    for layout in ("a session each", "one shared session", "shared, one intake"):
        child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_receive", "_publish", str(port), str(peers),
                                  str(seconds + 8.0)])
        time.sleep(1.0)
        session = open_session(ZenohSettings(connect=endpoint)) if layout != "a session each" else None
        intake = SharedIntake(session, SWARM, False).open() if layout == "shared, one intake" else None
        links = [PeerLink(None if session else ZenohSettings(connect=endpoint), SWARM, k + 1, session=session,
                          intake=intake).open() for k in range(agents)]
        try:
            links[0].wait_for_peers([100], 20.0)
            time.sleep(2.0)
            _drain_for(links, 1.0, intake)
            results[layout] = _drain_for(links, seconds, intake)
        finally:
            for link in links:
                link.close()
            if intake is not None:
                intake.close()
            if session is not None:
                session.close()
            child.wait()
    print(f"{agents} agents hearing {peers} vehicles at 20 Hz ({20 * peers} states/s), {seconds:g} s each")
    _table("layout", "delivered", "state", results, seconds)


def bench_inbox(states: int, gap_ms: float) -> None:
    import ctypes

    import zenoh

    from swarm_agent.transport.peers import DEFAULT_INBOX_SIZE

    class MallInfo2(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                         "fsmblks", "uordblks", "fordblks", "keepcost")]

    mallinfo2 = ctypes.CDLL("libc.so.6").mallinfo2
    mallinfo2.restype = MallInfo2

    def in_use() -> int:
        info = mallinfo2()
        return info.uordblks + info.hblkhd

    results = {}
    for name, extra in (("zenoh's batch size", {}), ("batch size 4,096", {"transport/link/tx/batch_size": 4096})):
        endpoint = [f"tcp/127.0.0.1:{_free_port()}"]
        receiving = open_session(ZenohSettings(listen=endpoint, extra_json5=extra))
        sending = open_session(ZenohSettings(connect=endpoint, extra_json5=extra))
        try:
            inbox = receiving.declare_subscriber(state_key(SWARM, 2), zenoh.handlers.RingChannel(DEFAULT_INBOX_SIZE))
            pub = sending.declare_publisher(state_key(SWARM, 2))
            state = encode_peer_state(PeerState(2, 1, 1000.0, (0.0, 0.0), (0.0, 1.0), 0.0, 12.0))
            while inbox.try_recv() is None:  # until the two sessions have met
                pub.put(state)
                time.sleep(0.05)
            time.sleep(0.5)
            while inbox.try_recv() is not None:
                pass
            before = in_use()
            for _ in range(states):
                pub.put(state)
                time.sleep(gap_ms / 1e3)
            time.sleep(1.0)
            held = in_use() - before
            waiting = 0
            while inbox.try_recv() is not None:
                waiting += 1
            results[name] = (waiting, held / max(waiting, 1) / 1024, (in_use() - before) / 1024)
        finally:
            sending.close()
            receiving.close()
    print(f"{states} states {gap_ms:g} ms apart left waiting in an inbox of {DEFAULT_INBOX_SIZE}")
    print(f"{'batch':<20} {'waiting':>8} {'KiB each':>9} {'KiB left once read':>19}")
    for name, (waiting, each, left) in results.items():
        print(f"{name:<20} {waiting:>8} {each:>9.1f} {left:>19.1f}")
    first, second = results
    ratio = results[second][1] / max(results[first][1], 1e-9)
    print(f"{second} keeps {ratio:.3f} of {first}'s memory per state waiting")


def _table(what: str, counted: str, unit: str, results: dict[str, tuple[int, float]], seconds: float) -> None:
    """The figures of each way (count, CPU s), and each later one's cost as a ratio of the first's."""
    print(f"{what:<22} {counted:>10} {'CPU s':>7} {'us/' + unit:>11} {'CPU %':>6}")
    per = {}
    for name, (count, cpu) in results.items():
        per[name] = 1e6 * cpu / max(count, 1)
        print(f"{name:<22} {count:>10} {cpu:>7.2f} {per[name]:>11.1f} {100 * cpu / seconds:>6.1f}")
    first, *later = results
    for name in later:
        print(f"{name} costs {per[name] / per[first]:.2f} of {first} per {unit}")


def main() -> None:
    if sys.argv[1:2] == ["_publish"]:
        publisher(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    mav = sub.add_parser("mavlink")
    mav.add_argument("--seconds", type=float, default=20.0)
    mav.add_argument("--speedup", type=float, default=20.0)
    backlog = sub.add_parser("backlog")
    backlog.add_argument("--stall", type=float, default=10.0)
    backlog.add_argument("--speedup", type=float, default=20.0)
    inbox = sub.add_parser("inbox")
    inbox.add_argument("--states", type=int, default=1000)
    inbox.add_argument("--gap-ms", type=float, default=2.0)
    zen = sub.add_parser("zenoh")
    zen.add_argument("--seconds", type=float, default=20.0)
    zen.add_argument("--agents", type=int, default=8)
    zen.add_argument("--peers", type=int, default=32)
    args = parser.parse_args()
    if args.what == "mavlink":
        bench_mavlink(args.seconds, args.speedup)
    elif args.what == "backlog":
        bench_backlog(args.stall, args.speedup)
    elif args.what == "inbox":
        bench_inbox(args.states, args.gap_ms)
    else:
        bench_zenoh(args.seconds, args.agents, args.peers)


if __name__ == "__main__":
    main()
