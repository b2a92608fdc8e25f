"""What the operator's console costs a paced run: the same ``marths run --pace`` without a console, with the console
served and no browser, with a headless Chromium watching the page (playwright, polling at the page's 20 Hz), and with
the browser closed after the first second plus four stalled clients (requests never read).

Each variant is the real command in its own process (``marths run ... --json``): the loop's compute p99.9 (% of the
period), its median step time, the deadline misses, and for the console variants the loop's publish cost (``console``
in the run's JSON); for the browser the page's update rate and its sample-to-screen latency (the newest row's publish
time, the loop's wall clock, against the browser's clock once the frame is painted). The variants are interleaved in
each of ``--repeat`` rounds; the medians over the rounds are printed and written to ``--json``. ``--idle-ab`` (with
``--realtime``) adds every variant as ``VARIANT/idle``, interleaved: the same real-time settings with the CPUs free to
enter idle states between steps (no CPU latency request), which ``--realtime`` otherwise forbids. ``--shield`` runs
with ``[loop] shield = true`` (every other process, the browser included, off the loop's CPU for the run);
``--shield-ab`` adds every variant as ``VARIANT/shield``, interleaved.

    python benchmarks/bench_console.py [--repeat 3] [--duration 10] [--plant identified|physical] [--realtime]
                                       [--browser-cpus 0] [--variants plain,console,browser,closed] [--idle-ab]
                                       [--shield | --shield-ab]
                                       [--screenshot docs/figures/console.png] [--json bench_console.json]

Needs playwright and Debian's chromium (the test extra, .ci/run).
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import queue
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

VARIANTS = ("plain", "console", "browser", "closed")
URL_RE = re.compile(r"marths console: (http://\S+)")


class Run:
    """``marths run`` in a subprocess, its stderr read in a thread (the console's URLs)."""

    def __init__(self, args, cwd):
        self.p = subprocess.Popen([sys.executable, "-m", "marths.cli", "run", *args], cwd=cwd,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.q: queue.Queue = queue.Queue()
        self.err: list = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stderr:
            self.err.append(line)
            self.q.put(line)

    def url(self, timeout=120.0) -> str:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            try:
                m = URL_RE.search(self.q.get(timeout=1.0))
            except queue.Empty:
                if self.p.poll() is not None:
                    break
                continue
            if m:
                return m.group(1)
        raise SystemExit(f"marths run --live printed no URL: {''.join(self.err)[-2000:]}")

    def result(self, timeout=600.0) -> dict:
        out, _ = self.p.communicate(timeout=timeout)
        if self.p.returncode not in (0, 2):
            raise SystemExit(f"marths run failed ({self.p.returncode}): {''.join(self.err)[-2000:]}")
        return json.loads(out)


def stall(url: str, n: int) -> list:
    """``n`` clients that ask for the live data and never read the answer (a browser frozen mid-request)."""
    host, port = re.match(r"http://([^:/]+):(\d+)", url).groups()
    token = url.split("token=")[1]
    socks = []
    for _ in range(n):
        s = socket.create_connection((host, int(port)))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.sendall(f"GET /api/live?since=0&max=20000 HTTP/1.1\r\nHost: {host}\r\nX-Marths-Token: {token}\r\n\r\n"
                  .encode())
        socks.append(s)
    return socks


def one(variant: str, base: list, cwd: str, browser, shot: str | None, duration: float) -> dict:
    if variant == "plain":
        return {"run": Run(base, cwd).result()}
    if variant == "console":
        return {"run": Run([*base, "--live", "--live-port", "0", "--autostart"], cwd).result()}
    run = Run([*base, "--live", "--live-port", "0"], cwd)
    url = run.url()
    page = browser.new_page(viewport={"width": 1360, "height": 1800})   # every panel on the screen, drawn
    page.goto(url)
    page.wait_for_function("() => window.marthsConsole && window.marthsConsole.state === 'idle'", timeout=60000)
    page.click("#btn-arm")
    page.wait_for_function("() => window.marthsConsole.state === 'armed'", timeout=60000)
    t0 = time.monotonic()
    page.click("#btn-start")
    out = {}
    if variant == "browser":
        if shot:
            page.wait_for_function(f"() => window.marthsConsole.end !== null || (window.marthsConsole.last && "
                                   f"window.marthsConsole.last[0] > {0.6 * duration})", timeout=(duration + 60) * 1000)
            page.screenshot(path=shot, full_page=True)
        page.wait_for_function("() => window.marthsConsole.end !== null", timeout=(duration + 120) * 1000)
        wall = time.monotonic() - t0
        out["page"] = page.evaluate("() => ({latency: window.marthsConsole.latencySummary(), polls: "
                                    "window.marthsConsole.polls, rows: window.marthsConsole.rows, errors: "
                                    "window.marthsConsole.errors, publish: window.marthsConsole.publish})")
        out["page"]["updates_hz"] = out["page"]["polls"] / wall
        page.close()
    else:                                   # closed: watch the first second, then close; stall 4 clients
        page.wait_for_function("() => window.marthsConsole.end !== null || (window.marthsConsole.last && "
                               "window.marthsConsole.last[0] > 1.0)", timeout=(duration + 60) * 1000)
        page.close()
        socks = stall(url, 4)
        out["stalled_clients"] = len(socks)
    out["run"] = run.result()
    if variant == "closed":
        for s in socks:
            s.close()
    return out


def figures(r: dict) -> dict:
    t = r["run"]["timing"]
    period = 1e6 * r["run"]["dt"]
    out = {"step_us_median": t["step_us_median"], "compute_us_p999": t["compute_us_p999"],
           "compute_p999_pct": 100 * t["compute_us_p999"] / period, "deadline_misses": t["deadline_misses"],
           "longest_miss_run": t["longest_miss_run"], "aborted": r["run"].get("aborted")}
    c = r["run"].get("console")
    if c:
        out.update({"publish_us_median": c.get("publish_us_median"), "publish_us_p99": c.get("publish_us_p99"),
                    "publish_us_max": c.get("publish_us_max")})
    pg = r.get("page")
    if pg:
        lat = pg["latency"] or {}
        out.update({"updates_hz": pg["updates_hz"], "latency_ms_p50": lat.get("p50"),
                    "latency_ms_p99": lat.get("p99"), "latency_ms_max": lat.get("max"), "page_errors": pg["errors"]})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--plant", default="identified", help="identified (default) or physical (the hydraulics panel)")
    ap.add_argument("--realtime", action="store_true", help="the runs with --realtime (SCHED_FIFO, a CPU of their "
                    "own, where permitted) instead of --pace")
    ap.add_argument("--browser-cpus", metavar="LIST", help="run the browser on these CPUs only (e.g. 0): what an "
                    "isolated core for the loop gives (docs/realtime.md); with --realtime the loop takes the last CPU")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    ap.add_argument("--shield", action="store_true", help="with --realtime: [loop] shield = true, the other "
                    "processes (the browser too) moved off the loop's CPU while each run lasts (docs/realtime.md)")
    ap.add_argument("--shield-ab", action="store_true", help="with --realtime: every variant also as VARIANT/shield, "
                    "interleaved")
    ap.add_argument("--idle-ab", action="store_true", help="with --realtime: every variant also as VARIANT/idle, "
                    "interleaved: the same real-time settings but the CPUs free to enter idle states (no CPU latency "
                    "request; docs/realtime.md)")
    ap.add_argument("--screenshot", help="write a screenshot of the page during the first browser run (PNG)")
    ap.add_argument("--json", help="write the figures to this JSON file")
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    for v in variants:
        if v not in VARIANTS:
            raise SystemExit(f"--variants: {v!r} is not one of {', '.join(VARIANTS)}")
    if args.idle_ab and not args.realtime:
        raise SystemExit("--idle-ab needs --realtime")
    if (args.shield or args.shield_ab) and not args.realtime:
        raise SystemExit("--shield and --shield-ab need --realtime")
    if args.idle_ab:
        variants = [w for v in variants for w in (v, v + "/idle")]
    if args.shield_ab:
        variants = [w for v in variants for w in (v, v + "/shield")]
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise SystemExit("no chromium on PATH (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    cwd = tempfile.mkdtemp(prefix="bench_console_")
    base = ["--realtime" if args.realtime else "--pace", "--duration", str(args.duration), "--plant", args.plant, "--json", "-q", "--no-figures",
            "--output", "runs"]
    if args.plant == "physical":
        base += ["--specimen", "steel-column"]
    # --realtime without its CPU latency request: the same settings given explicitly (docs/realtime.md)
    cpus = sorted(os.sched_getaffinity(0))
    idle_cfg = Path(cwd) / "idle.toml"
    idle_cfg.write_text(f"[loop]\npace = true\ncpu = {cpus[-1]}\npriority = 50\nlock_memory = true\n"
                        f"spin_us = 600\n" + ("shield = true\n" if args.shield else ""))
    idle_base = [str(idle_cfg), *base[1:]]
    shield_cfg = Path(cwd) / "shield.toml"
    shield_cfg.write_text("[loop]\nshield = true\n")
    shield_base = [str(shield_cfg), *base]
    if args.shield:
        base = shield_base
    rows = {v: [] for v in variants}
    everywhere = os.sched_getaffinity(0)
    if args.browser_cpus:            # the browser (and playwright's driver) inherit this; the runs do not
        os.sched_setaffinity(0, {int(c) for c in args.browser_cpus.split(",")})
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True)
        os.sched_setaffinity(0, everywhere)
        subprocess.run([sys.executable, "-m", "marths.cli", "run", "--duration", "0.5", "--plant", args.plant, "-q",
                        "--no-figures", "--output", "runs"], cwd=cwd, capture_output=True)   # warm the caches
        shot = args.screenshot
        for i in range(args.repeat):
            for v in variants:
                idle = v.endswith("/idle")
                r = one(v.split("/")[0], idle_base if idle else shield_base if v.endswith("/shield") else base, cwd,
                        browser,
                        shot if v == "browser" else None, args.duration)
                if v == "browser" and shot:
                    shot = None
                f = figures(r)
                rows[v].append(f)
                extra = ""
                if "updates_hz" in f:
                    extra = (f", page {f['updates_hz']:.1f} Hz, sample->screen p50/p99/max "
                             f"{f['latency_ms_p50']:.0f}/{f['latency_ms_p99']:.0f}/{f['latency_ms_max']:.0f} ms")
                if f.get("publish_us_median") is not None:
                    extra += (f", publish median/p99/max {f['publish_us_median']:.1f}/{f['publish_us_p99']:.1f}/"
                              f"{f['publish_us_max']:.1f} us")
                print(f"  round {i + 1} {v:<8} step median {f['step_us_median']:.1f} us, compute p99.9 "
                      f"{f['compute_us_p999']:.1f} us ({f['compute_p999_pct']:.1f} % of the period), "
                      f"{f['deadline_misses']} misses (longest run {f['longest_miss_run']})" + extra
                      + (f"; ABORTED: {f['aborted']}" if f["aborted"] else ""), flush=True)
        browser.close()
    med = {v: {k: statistics.median(r[k] for r in rs) for k in rs[0] if isinstance(rs[0][k], (int, float))
               and all(isinstance(r.get(k), (int, float)) for r in rs)} for v, rs in rows.items() if rs}
    print(f"console cost, {args.duration:g} s {'--realtime' if args.realtime else 'paced'} runs at 1 kHz "
          f"({args.plant} plant), median of {args.repeat} rounds:")
    for v, m in med.items():
        line = (f"  {v:<8} step median {m['step_us_median']:.1f} us   compute p99.9 {m['compute_us_p999']:.1f} us "
                f"({m['compute_p999_pct']:.1f} % of the period)   misses {m['deadline_misses']:g}")
        if "updates_hz" in m:
            line += (f"   page {m['updates_hz']:.1f} Hz, sample->screen p50 {m['latency_ms_p50']:.0f} ms, p99 "
                     f"{m['latency_ms_p99']:.0f} ms, max {m['latency_ms_max']:.0f} ms")
        print(line)
    for sfx in ("", "/idle", "/shield"):
        b_, c_, p_ = "browser" + sfx, "console" + sfx, "plain" + sfx
        if b_ not in med or (c_ not in med and p_ not in med):
            continue
        ref = c_ if c_ in med else p_
        d = 100 * (med[b_]["step_us_median"] / med[ref]["step_us_median"] - 1)
        # the same comparison round by round (the variants of a round run back to back: the host's drift between
        # rounds, often larger than the effect, cancels in the ratio), and its median over the rounds
        paired = [100 * (b["step_us_median"] / r["step_us_median"] - 1) for b, r in zip(rows[b_], rows[ref])]
        print(f"  {b_} attached vs {ref}: step median {d:+.1f} % (the medians' ratio), round by round "
              f"{', '.join(f'{x:+.0f}' for x in paired)} %: median {statistics.median(paired):+.1f} %; compute "
              f"p99.9 {med[b_]['compute_p999_pct']:.1f} % of the period")
        med[b_]["step_vs_" + ref.split("/")[0] + "_pct_paired_median"] = statistics.median(paired)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"benchmark": "bench_console", "duration_s": args.duration, "repeat": args.repeat,
                       "clock": "realtime" if args.realtime else "pace", "browser_cpus": args.browser_cpus,
                       "plant": args.plant, "medians": med, "runs": rows, "python": _platform.python_version(),
                       "machine": _platform.machine(), "cpus": os.cpu_count()}, fh, indent=1)
    shutil.rmtree(cwd, ignore_errors=True)


if __name__ == "__main__":
    main()
