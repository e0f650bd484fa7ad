"""The ``jaql`` command line: a thin dispatcher over learner, sim and server."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from learner.experiments.benches import all_benches


class DefaultsShown(argparse.HelpFormatter):
    """Help that ends with each option's default, unless the help already gives it or the
    option has none worth showing (None, off)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        shown = action.default is not None and action.default is not False  # 0 is shown
        if "(default" in text or not shown or action.default == argparse.SUPPRESS:
            return text
        return text + " (default %(default)s)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand and bench."""
    parser = argparse.ArgumentParser(
        prog="jaql", description="JAQL Studio: teach a robot by demonstration and reinforcement."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    serve = commands.add_parser("serve", help="start the studio: open http://127.0.0.1:8000")
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    serve.add_argument(
        "--data-dir",
        type=Path,
        default=Path("jaql-data"),
        help="where sessions are kept (default ./jaql-data)",
    )
    serve.add_argument(
        "--token",
        help="access token; needed, and generated if not given, when --host is not loopback",
    )
    serve.add_argument(
        "--save-every",
        type=float,
        default=60.0,
        metavar="SECONDS",
        help="save each running session's learner this often (default 60)",
    )
    serve.add_argument("--no-viewer", action="store_true", help="do not start the 3-D view")
    serve.set_defaults(run=run_serve, json=None)
    bench = commands.add_parser("bench", help="reproduce a figure or table of the dissertation")
    benches = bench.add_subparsers(dest="bench", required=True, metavar="NAME")
    from server.benches import SERVER_BENCHES  # lazily: the benches need the server's packages

    for entry in [*all_benches(), *SERVER_BENCHES]:
        sub = benches.add_parser(
            entry.name, help=entry.help, description=entry.help, formatter_class=DefaultsShown
        )
        sub.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
        entry.add_arguments(sub)
        sub.set_defaults(run=entry.run)
    return parser


def run_serve(args: argparse.Namespace) -> dict:
    """Run the studio in this process until Ctrl-C (one uvicorn worker: one viser server)."""
    import secrets

    import uvicorn

    from server.app import create_app
    from server.settings import LOCAL_HOSTS, Settings

    token = args.token
    if args.host not in LOCAL_HOSTS and not token:
        token = secrets.token_urlsafe(24)
    settings = Settings(
        host=args.host,
        port=args.port,
        data_dir=args.data_dir,
        token=token,
        viewer=not args.no_viewer,
        save_every=args.save_every,
    )
    address = f"http://{args.host}:{args.port}/"
    print(f"JAQL Studio at {address}" + (f"?token={token}" if token else ""), flush=True)
    print(f"sessions are kept in {args.data_dir.resolve()}", flush=True)
    uvicorn.run(
        create_app(settings), host=args.host, port=args.port, workers=1, log_level="warning"
    )
    return {}


def write_json(path: Path, figures: dict) -> None:
    """Write figures to PATH, making its folder; a clear error if that is impossible."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(figures, indent=2) + "\n")
    except OSError as error:
        raise SystemExit(f"jaql: cannot write --json {str(path)!r}: {error.strerror}") from error


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``jaql`` console script."""
    args = build_parser().parse_args(argv)
    try:
        figures = args.run(args)
    except ValueError as error:
        print(f"jaql: {error}", file=sys.stderr)
        return 2
    if getattr(args, "plot", None):  # every bench given --plot has written it
        print(f"plot written to {args.plot}")
    if args.json is not None:
        write_json(args.json, figures)
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
