"""Dashboard latency and load, end to end through a real server, worker processes and Chromium.

    python benchmarks/dashboard.py [--estops 5] [--viewers 3] [--sessions 1,2,8] [--seconds 10]

Prints:
1. e-stop click -> robot hold: from the browser's click (Date.now() sent with the request) to the
   worker's tick that sent the hold to the (sim) robot, over `--estops` running sessions;
2. session tick -> plot: from the worker sampling a state to each of `--viewers` open pages
   drawing it on the canvas (p50/p95/max over every update of a running session);
3. `--sessions` concurrent real-time (1 kHz) simulated sessions (one run per count): per session the tick lateness
   (p50/p99/max), the late ticks, its process's CPU per tick, whether it ran at real-time priority (the
   manager admits as many as fit, `studio.dashboard.live.RT_CORE_SHARE`) and whether the safety monitor
   held the robot for lateness; then the cores the sessions need at 1 kHz against the machine's.
Browser and Python share the machine's clock (time.time / Date.now), so the differences are real.
"""
from __future__ import annotations

import argparse
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PASSWORD = "benchmark password"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]


def _clinic(folder: Path):
    from argon2 import PasswordHasher

    from studio.clinic import access, records, store

    access._hasher = PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)  # logins are not measured
    url = f"sqlite:///{folder / 'clinic.db'}"
    admin = store.initialise(url, "Bench", "admin", PASSWORD)
    db = store.ClinicStore(url)
    ann = store.add_user(db, admin, "ann", "therapist", PASSWORD)
    patient = records.add_patient(db, ann, name="Bench Patient", birth_date="1950-01-01", mrn="B1",
                                  affected_side="left", diagnosis="I63.9")["id"]
    db.close()
    return url, patient


def _serve(url: str, folder: Path):
    import uvicorn

    from studio.dashboard.app import DashboardConfig, create_app

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(DashboardConfig(db_url=url, sessions_dir=folder / "sessions"))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    return server, thread, f"http://127.0.0.1:{port}", app


def _wait(condition, timeout=180.0, every=0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(every)
    raise TimeoutError("benchmark: waited too long")


def _start(client, patient, n, seconds, realtime):
    ids = []
    for _ in range(n):
        reply = client.post("/api/live", json={"patient_id": patient, "task": "drawer", "seconds": seconds,
                                               "realtime": realtime})
        reply.raise_for_status()
        ids.append(reply.json()["id"])
    return ids


def _live(client):
    return {s["id"]: s for s in client.get("/api/live").json()}


def _running(client, ids):
    live = _live(client)
    return all(live[i]["status"] == "running" and live[i]["state"].get("t", 0) > 0.2 for i in ids)


def _page(browser, url):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(url + "/login")
    page.fill("#username", "ann")
    page.fill("#password", PASSWORD)
    page.click("#login-button")
    page.wait_for_url(url + "/")
    page.wait_for_selector("#patients li")
    return page


def _stats_ms(values) -> str:
    v = np.asarray(values, float) * 1000
    return f"p50 {np.percentile(v, 50):.1f} ms, p95 {np.percentile(v, 95):.1f} ms, max {v.max():.1f} ms (n={v.size})"


def bench_estop(browser, url, client, patient, n, viewers):
    ids = _start(client, patient, n, 600, realtime=False)
    pages = [_page(browser, url) for _ in range(viewers)]
    page = pages[0]  # the one clicked; the others watch
    _wait(lambda: _running(client, ids))
    page.wait_for_selector(f".card[data-live-id='{ids[-1]}'][data-status='running']")
    delays, to_server = [], []
    for sid in ids:
        page.click(f".card[data-live-id='{sid}'] button[data-command='estop']")
        held = _wait(lambda: _live(client)[sid]["held"], every=0.02)
        assert held["hold"], "the robot did not hold"
        delays.append(held["held_wall"] - held["estop_wall"])
        to_server.append(held["received_wall"] - held["estop_wall"])
    print(f"e-stop click -> robot hold ({n} sessions running, fast mode, {viewers} viewers): {_stats_ms(delays)}")
    print(f"  of which click -> server: {_stats_ms(to_server)}")
    client.post("/api/live/stop-all", json={})
    for page in pages:
        page.close()
    _wait(lambda: all(s["ended"] for s in _live(client).values()))


def bench_plot(browser, url, client, patient, viewers, seconds=8.0):
    pages = [_page(browser, url) for _ in range(viewers)]
    (sid,) = _start(client, patient, 1, 600, realtime=True)
    _wait(lambda: _running(client, [sid]))
    for page in pages:
        page.evaluate("window.dashboard.latencies.length = 0")
    time.sleep(seconds)
    latencies = [page.evaluate("window.dashboard.latencies.slice()") for page in pages]
    rates = [len(v) / seconds for v in latencies]
    client.post(f"/api/live/{sid}/stop", json={})
    print(f"session tick -> plot drawn, {viewers} viewers, one real-time session: "
          f"{_stats_ms(np.concatenate(latencies))}; updates per viewer {', '.join(f'{r:.1f}' for r in rates)} Hz")
    for page in pages:
        page.close()
    _wait(lambda: all(s["ended"] for s in _live(client).values()))


def bench_load(client, patient, n, seconds):
    ids = _start(client, patient, n, seconds, realtime=True)
    started = time.monotonic()
    _wait(lambda: all(s["ended"] for i, s in _live(client).items() if i in ids), timeout=120 + 10 * seconds)
    live = _live(client)
    print(f"{n} concurrent real-time sessions of {seconds:g} s (drawer, sim robot, virtual patient; "
          f"wall {time.monotonic() - started:.1f} s incl. start):")
    for sid in ids:
        s, out = live[sid], live[sid]["outcome"] or {}
        late = out.get("lateness") or {}
        if not late:
            print(f"  {sid}: {s['status']} {s['error'] or ''}")
            continue
        print(f"  {sid}: {s['status']:9s} ticks {late['ticks']:6d}  lateness p50 {late['p50_s'] * 1e3:6.3f} ms  "
              f"p99 {late['p99_s'] * 1e3:7.3f} ms  max {late['max_s'] * 1e3:7.1f} ms  late ticks "
              f"{late['late_ticks'] / late['ticks']:6.1%}  cpu {out.get('cpu_per_tick_s', 0) * 1e6:4.0f} us/tick  {out.get('priority') or '?':8s} "
              f"safety {out.get('safety') or 'ok'}")
    cpu = [live[i]["outcome"].get("cpu_per_tick_s") or 0 for i in ids if live[i]["outcome"]]
    print(f"  the sessions need {sum(cpu) * 1e3:.2f} of the machine's {os.cpu_count()} cores at 1 kHz "
          f"(load average {os.getloadavg()[0]:.1f} at the end)")


def main() -> int:
    import httpx
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--estops", type=int, default=5)
    parser.add_argument("--viewers", type=int, default=3)
    parser.add_argument("--sessions", default="1,2,8", help="how many concurrent real-time sessions, one run each "
                                                           "(comma-separated; default 1,2,8)")
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rs-dash-bench-", ignore_cleanup_errors=True) as tmp:
        folder = Path(tmp)
        url_db, patient = _clinic(folder)
        server, thread, url, _ = _serve(url_db, folder)
        client = httpx.Client(base_url=url, timeout=60)
        client.post("/api/login", json={"username": "ann", "password": PASSWORD}).raise_for_status()
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
                bench_estop(browser, url, client, patient, args.estops, args.viewers)
                bench_plot(browser, url, client, patient, args.viewers)
                browser.close()
            for n in (int(x) for x in args.sessions.split(",")):
                bench_load(client, patient, n, args.seconds)
        finally:
            client.close()
            server.should_exit = True
            thread.join(timeout=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
