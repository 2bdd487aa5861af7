"""`gaitpref serve`: the interactive web app (FastAPI + uvicorn).

Describe a behaviour, rank a few candidates, get it. Data (SQLite + rollout files) lives in
--data-dir (default: $GAITPREF_DATA_DIR, else the user's data directory)."""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

from gaitpref.language.config import BACKENDS  # stdlib-only module: still a light import

DATA_ENV = "GAITPREF_DATA_DIR"
LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")  # uvicorn's


def default_data_dir() -> Path:
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_dir("gaitpref"))


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000; 0 picks a free one)")
    parser.add_argument("--db", type=Path, default=None,
                        help="SQLite file (default DATA_DIR/gaitpref.sqlite3)")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help=f"where the database and rollouts live (default ${DATA_ENV} or the "
                             "user data directory)")
    parser.add_argument("--backend", choices=BACKENDS, default="offline",
                        help="candidate generator (default offline: the embedded prior)")
    parser.add_argument("--policy", choices=("controller", "learned"), default="controller",
                        help="policy that plays each omega (default controller: the gait controller; learned: the "
                             "shipped robot-format gait policy, the one `gaitpref export` writes for the robot)")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="length of each rollout in seconds (default 10)")
    parser.add_argument("--no-videos", action="store_true",
                        help="do not render MP4s in the background (they are still rendered on "
                             "request for export)")
    parser.add_argument("--study", type=Path, default=None,
                        help="run the user study described by this TOML file")
    parser.add_argument("--max-queue", type=int, default=8,
                        help="requests that may wait for the simulator at once; one more is told "
                             "503 with Retry-After (default 8)")
    parser.add_argument("--max-sessions", type=int, default=1000,
                        help="refuse new sessions once the database holds this many (default "
                             "1000; a session's rollouts take about 2.5 MB)")
    parser.add_argument("--min-free-mb", type=int, default=500,
                        help="refuse work that writes rollouts when the data directory's disk "
                             "has less free space than this (default 500 MB)")
    parser.add_argument("--log-level", default="warning", type=str.lower, choices=LOG_LEVELS,
                        help="the server's log level (default warning)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="simulate in N worker processes on this machine, N requests at once "
                             "(default: in the server process, one at a time); with --ray alone, "
                             "the local cluster's CPUs")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="simulate on a Ray cluster, as many requests at once as it has CPUs: "
                             "a local one started with the server (no ADDRESS), or the running "
                             "cluster at ADDRESS (its head's HOST:PORT, or auto; serve from one of "
                             "its machines)")


def _check(args: argparse.Namespace) -> None:
    """Every argument and the files they name, checked before anything loads."""
    from gaitpref.errors import ConfigError

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be in [0, 65535], got {args.port}")
    if not 0.5 <= args.seconds <= 60:
        raise ConfigError(f"--seconds must be in [0.5, 60], got {args.seconds}")
    if not 1 <= args.max_queue <= 32:
        raise ConfigError(f"--max-queue must be in [1, 32], got {args.max_queue}")
    if args.max_sessions < 1:
        raise ConfigError(f"--max-sessions must be at least 1, got {args.max_sessions}")
    if args.min_free_mb < 0:
        raise ConfigError(f"--min-free-mb must be at least 0, got {args.min_free_mb}")
    if args.workers is not None and not 1 <= args.workers <= 32:
        raise ConfigError(f"--workers must be in [1, 32], got {args.workers}")
    if args.ray is not None:
        from gaitpref.executor import check_ray_address

        check_ray_address(args.ray, args.workers)  # a second's check, before the models load
    if args.study is not None:
        if not args.study.is_file():
            raise ConfigError(f"no study file {args.study}")
        from gaitpref.app.user_study import load_user_study

        load_user_study(args.study)  # a bad file fails now, before the models load
    if args.backend == "openai":  # its config and credentials (no request is sent)
        from gaitpref.language.config import load_config
        from gaitpref.language.llm import ChatClient

        ChatClient(load_config(backend="openai"))


def _settings(args: argparse.Namespace):
    """The app's settings, its data directory made private and its database checked."""
    from gaitpref.app.service import Settings
    from gaitpref.app.store import prepare_database
    from gaitpref.errors import ConfigError

    os.environ.setdefault("MUJOCO_GL", "egl")
    # Everything the server writes (database, rollouts, videos, temp folders) is private,
    # whatever umask it was started with: a session's rollouts are its participant's
    os.umask(0o077)
    data_dir = (args.data_dir or default_data_dir()).expanduser()
    try:
        data_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the data directory {data_dir}: {exc.strerror or exc}") from None
    settings = Settings(data_dir=data_dir, db_path=args.db, backend=args.backend,
                        policy=args.policy, seconds=args.seconds, videos=not args.no_videos,
                        max_queue=args.max_queue, max_sessions=args.max_sessions,
                        min_free_mb=args.min_free_mb)
    prepare_database(settings.db)  # a wrong --db fails now, before the models load
    try:  # fail here with one line rather than inside the server's start-up
        from gaitpref.policies.base import make_policy

        make_policy(args.policy)
    except ImportError as exc:
        raise ConfigError(f"the {args.policy} policy is not available: {exc}") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"the {args.policy} policy cannot be loaded: {exc}") from None
    return settings


def run(args: argparse.Namespace) -> int:
    _check(args)
    from gaitpref.app.guard import allowed_hosts  # light: stdlib and starlette's types

    sock = listen_socket(args.host, args.port)  # a bad host or a busy port fails now, in one line
    hosts = allowed_hosts(args.host)
    if hosts is None:
        print(f"gaitpref serve: warning: --host {args.host} is not a loopback address: anyone who "
              "can reach this machine can use the app, read the saved behaviours and change any "
              "session whose id they learn (there is no login); keep to a trusted network",
              file=sys.stderr, flush=True)
    settings = _settings(args)
    import uvicorn

    from gaitpref.app.guard import KEEP_ALIVE, RequestGuard, deadline_protocol
    from gaitpref.app.server import MAX_BODY, create_app
    from gaitpref.executor import make_executor

    executor = make_executor(args.ray, args.workers)  # closed by the app when it stops
    if args.ray is not None or args.workers is not None:
        print(f"gaitpref serve: simulating on {executor.describe()}", flush=True)
    app = create_app(settings, executor)
    if args.study is not None:
        from gaitpref.app.user_study import attach_user_study

        attach_user_study(app, args.study)
        print(f"gaitpref serve: user study from {args.study}; participants open /study", flush=True)
    print(f"gaitpref serve: data in {settings.data_dir}, database {settings.db}", flush=True)
    config = uvicorn.Config(RequestGuard(app, MAX_BODY, hosts), host=args.host, port=args.port,
                            log_level=args.log_level, access_log=False,
                            http=deadline_protocol(), timeout_keep_alive=KEEP_ALIVE)
    server = uvicorn.Server(config)
    _announce(server, args.host)
    server.run(sockets=[sock])
    return 0


def listen_socket(host: str, port: int):
    """The server's socket, bound now: uvicorn binds after the models load and answers a busy
    port or an unknown host with a log line and exit code 1 (its Config.bind_socket)."""
    import socket

    from gaitpref.errors import ConfigError

    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                             flags=socket.AI_PASSIVE)[0]
    except (socket.gaierror, UnicodeError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, socket.gaierror) else str(exc)
        raise ConfigError(f"--host {host!r} is not an address of this machine: {reason}") from None
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
        sock.bind(address)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ConfigError(f"port {port} on {host} is in use; stop what listens there or "
                              "give another --port (0 picks a free one)") from None
        raise ConfigError(f"cannot listen on {host} port {port}: {exc.strerror or exc}") from None
    sock.set_inheritable(True)
    return sock


def _announce(server, host: str) -> None:
    """Print the URL once uvicorn is listening (the port may have been 0)."""
    original = server.startup

    async def startup(sockets=None):
        await original(sockets=sockets)
        for s in server.servers:
            for sock in s.sockets:
                port = sock.getsockname()[1]
                print(f"gaitpref serve: ready on http://{host}:{port}/", flush=True)
                return

    server.startup = startup
