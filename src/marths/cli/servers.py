"""``marths target``, ``marths site`` and ``marths console``: the commands that serve until stopped — a plant over
UDP to a network client (docs/network.md), the experimental side of a test to OpenSees over OpenFresco's protocol
(docs/openfresco.md), and the operator's console of a folder's run records (docs/console.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import _announce_compile, _emit, _notes, _overrides, _run_timing, _say, _writes
from .hybrid import _print_table


# ------------------------------------------------------------------------------------------------------------ target
def cmd_target(args) -> int:
    """Serve the plant of a configuration over UDP to 'marths run --plant network --target HOST:PORT'."""
    from ..config import load_config
    from ..errors import ConfigError
    from ..procedures.target import serve

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port} is out of range [0, 65535] (0: any free port)")
    o = _overrides(args)
    o.pop("output", None)
    cfg = load_config(args.config, o)
    _notes(args)
    _announce_compile(args)

    def listening(host, port, d):   # always said, once: a client needs the port (--port 0 picks one)
        out = sys.stderr if args.json else sys.stdout
        out.write(f"marths target: listening on {host}:{port} (protocol {d['protocol']}, {d['plant']} plant, "
                  f"{d['actuators']} actuators, {d['sensors']} sensors, {d['load_cells']} load cells, dt = "
                  f"{1e3 * d['dt']:g} ms)\n")
        out.flush()

    res = serve(cfg, args.host, args.port, max_idle_s=args.max_idle_s, drop=args.drop, delay_ms=args.delay_ms,
                faults_from_s=args.faults_from, fault_seed=args.fault_seed, on_listen=listening,
                log=(lambda s: None) if args.quiet else None)
    if args.json:
        _emit("target", res, config=cfg, timing={"wall_s": res["wall_s"]})
        return 0
    print(f"marths target: stopped ({res['stopped']}) after {res['sessions']} sessions, {res['commands']} commands, "
          f"{res['refused']} datagrams refused" + (f", {res['dropped']} replies dropped and {res['delayed']} delayed "
                                                   "(fault injection)" if args.drop or args.delay_ms else ""))
    return 0


# -------------------------------------------------------------------------------------------------------------- site
def cmd_site(args) -> int:
    """Serve the experimental side of a test to one OpenFresco client (OpenSees genericClient)."""
    from ..config import load_config
    from ..procedures.site import serve

    o = _overrides(args)
    for key in ("host", "port", "mode"):
        v = getattr(args, key, None)
        if v is not None:
            o.setdefault("site", {})[key] = v
    cfg = load_config(args.config, o)
    _notes(args)
    _announce_compile(args)

    def listening(host, port):   # always said (on stderr): a client needs the port, --port 0 picks one
        sys.stderr.write(f"marths site: listening on {host}:{port} ({cfg['site']['mode']} mode; the experimental "
                         f"side: {cfg['setup']['kind']} setup, {cfg['plant']['model']} plant, "
                         f"{cfg['compensation']['mode']} compensation)\n")
        sys.stderr.flush()

    result = serve(cfg, on_listen=listening)
    site = result.summary["site"]
    if args.json:
        _emit("site", dict(result.summary), files=[result.output, *result.figures], config=cfg,
              timing=_run_timing(result))
    else:
        _say(args, f"marths site: client {site['client']}: {site['trials']} trial displacements, "
                   f"{site['commits']} commits, {site['refused']} messages refused; {site['ended']}")
        _print_table(result)
    return 2 if result.aborted else 0


# ----------------------------------------------------------------------------------------------------------- console
def cmd_console(args) -> int:
    """The operator's console without a run: the browser of a folder's run records (docs/console.md)."""
    from ..console import browse
    from ..errors import ConfigError

    runs = Path(args.runs)
    if not runs.is_dir():
        raise ConfigError(f"--runs {args.runs}: no such folder (the folder of the run records; 'marths run' writes "
                          "into marths_output)")

    def announce(urls):   # always said (on stderr): the URL carries the token
        sys.stderr.write(f"marths console: {urls['watch']}  (the run browser of {runs}; Ctrl-C stops it)\n")
        sys.stderr.flush()

    browse(runs, args.host, args.port, announce=announce)
    return 0


# ----------------------------------------------------------------------------------------------------------- parsers
def add_target_command(sub) -> None:
    """``marths target``: a plant served over UDP."""
    tg = sub.add_parser("target", help="serve a plant over UDP to 'marths run --plant network' (the real-time "
                        "network target)",
                        description="Serve the plant of a test (its [plant] model: identified, physical, lti or a "
                        "plug-in, with its [daq] and [[faults]]) to one network client at a time over UDP, in the "
                        "message of docs/network.md (protocol version 1): a hello resets the plant, each command "
                        "advances it one sample and is answered with its readings and a status word. Prints "
                        "'marths target: listening on HOST:PORT ...' once listening; stops on SIGTERM or Ctrl-C, or "
                        "after --max-idle-s without a datagram.")
    tg.add_argument("config", nargs="?", help="TOML test description (the same file the client runs)")
    tg.add_argument("--port", type=int, default=47300, help="UDP port (default 47300; 0: any free port, printed)")
    tg.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, loopback only)")
    tg.add_argument("--max-idle-s", type=float, help="stop after this many seconds without a datagram (default: "
                    "never)")
    tg.add_argument("--plant", help="plant served: identified (default), physical, lti or a plug-in")
    tg.add_argument("--specimen", help="specimen of the virtual LBCB: linear (default) or steel-column")
    tg.add_argument("--setup", help="setup the plant is built for (default platform)")
    tg.add_argument("--seed", type=int, help="seed of the plant's sensor noise (default 0)")
    tg.add_argument("--drop", type=float, default=0.0, help="fault injection: drop each reply with this "
                    "probability, 0-1 (default 0)")
    tg.add_argument("--delay-ms", type=float, default=0.0, help="fault injection: send each reply that is not "
                    "dropped this many ms late (default 0)")
    tg.add_argument("--faults-from", type=float, default=0.0, metavar="S", help="fault injection: from this time "
                    "of each session's plant time, s (default 0: from the first command)")
    tg.add_argument("--fault-seed", type=int, default=0, help="seed of the dropped replies (default 0)")
    tg.add_argument("--json", action="store_true", help="print one JSON object on stdout when it stops (the "
                    "listening line then goes to stderr)")
    tg.add_argument("--quiet", "-q", action="store_true", help="no messages on stderr (the listening line is "
                    "still printed)")
    tg.set_defaults(func=cmd_target)


def add_site_command(sub) -> None:
    """``marths site``: the experimental side of a test served to OpenSees."""
    st = sub.add_parser("site", help="serve the experimental side of a test to OpenSees (genericClient) over "
                        "OpenFresco's protocol", description="Listen for one OpenFresco client (OpenSees's "
                        "genericClient element, openseespy included) and serve it the experimental side of a test: "
                        "setup, compensator, plant, executive and record, as in 'marths run'. Each trial "
                        "displacement is imposed (step: ramp and hold; realtime: one loop step) and the measured "
                        "forces go back. Default: the Chapter 7 test's u_x (mm, kN) to a one-DOF client "
                        "(docs/openfresco.md).")
    st.add_argument("config", nargs="?", help="TOML test description; its [site] section maps the client's DOFs "
                    "('marths config')")
    st.add_argument("--port", type=int, help="TCP port (default 8090; 0: any free port, printed)")
    st.add_argument("--host", help="address to listen on (default 127.0.0.1, loopback only)")
    st.add_argument("--mode", choices=("step", "realtime"), help="step (ramp and hold each trial, default) or "
                    "realtime (each trial one loop step)")
    st.add_argument("--plant", help="plant (default identified)")
    st.add_argument("--compensation", help="outer-loop compensation (default ff+fb)")
    st.add_argument("--seed", type=int, help="seed of the plant's sensor noise (default 0)")
    _writes(st, "the record and the figures", json_help="print one JSON object on stdout: the run summary of "
            "'marths run --json' with 'site' (client, sizes, dofs, map, stiffness, actions, trials, commits, "
            "refused, ended)")
    st.set_defaults(func=cmd_site)


def add_console_command(sub) -> None:
    """``marths console``: the run browser of a folder."""
    co = sub.add_parser("console", help="the operator's console: browse the run records of a folder in a local "
                        "web page", description="Serve the operator's console without a run: a local web page "
                        "that lists the run records of a folder, shows one record's figures, metrics, "
                        "configuration and status (what 'marths inspect' prints) and overlays several runs. Prints "
                        "its URL, with its token, on stderr; a request without the token is refused. 'marths run "
                        "--live' serves the same page with the live view of a run (docs/console.md).")
    co.add_argument("--runs", default="marths_output", metavar="DIR", help="folder of the run records (default "
                    "marths_output)")
    co.add_argument("--port", type=int, default=8050, help="TCP port (default 8050; 0: any free port, printed)")
    co.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, loopback only)")
    co.set_defaults(func=cmd_console)
