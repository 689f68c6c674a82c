"""``slipwalk view DIR [--open] [--port N] [--rate R] [--no-serve]``: meshcat replay of a walk."""

from __future__ import annotations

import argparse
import logging
import signal
import time
from pathlib import Path

from slipwalk.core.errors import FieldError, UserError
from slipwalk.settings import Settings

__all__ = ["add_parser", "run"]

logger = logging.getLogger(__name__)

_FLAGS = {"rate_hz": "--rate", "force_scale": "--force-scale", "cone_height": "--cone-height"}


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "view",
        parents=[common],
        help="replay a walk in meshcat (robot, floor mu, slip states, forces, cones); "
        "writes DIR/view.html",
        description=(
            "Replay the walk of DIR (the output folder of `slipwalk walk`) in meshcat: the "
            "robot at the logged pose, the floor patches coloured by mu, each sole coloured by "
            "the predicted state (green no_slip, orange tends_to_slip, red slipping), the QP "
            "contact force of each stance foot as an arrow and the friction cone the QP used "
            "(half-angle atan(mu_qp)), on meshcat's animation timeline (Open Controls > "
            "Animations: play, pause, scrub). Always writes DIR/view.html, a self-contained "
            "page that opens offline; then serves the scene on 127.0.0.1 and prints its URL "
            "until Ctrl-C (on a remote machine: ssh -L PORT:127.0.0.1:PORT). The run's "
            "configuration is DIR/config.toml (--config replaces it, --set overrides it)."
        ),
    )
    p.add_argument("dir", metavar="DIR", help="walk output folder (holds log/, config.toml)")
    p.add_argument("--open", action="store_true", help="open the viewer in a web browser")
    p.add_argument(
        "--port", type=int, help="web port of the viewer (default: first free from 7000)"
    )
    p.add_argument(
        "--rate", type=float, default=30.0, help="animation frames per second of walk (Hz)"
    )
    p.add_argument(
        "--force-scale",
        type=float,
        default=5e-4,
        metavar="M_PER_N",
        help="length of the force arrows (m per N; default 5e-4: 1000 N is 0.5 m)",
    )
    p.add_argument(
        "--cone-height", type=float, default=0.25, help="height of the friction cones (m)"
    )
    p.add_argument(
        "--fixed-camera",
        action="store_true",
        help="keep the view still (default: it follows the robot along the floor)",
    )
    p.add_argument(
        "--no-serve", action="store_true", help="only write DIR/view.html, start no server"
    )
    p.set_defaults(run=run, default_config=None)


def run(args: argparse.Namespace, settings: Settings) -> int:
    """Write DIR/view.html, then serve the scene until Ctrl-C (unless ``--no-serve``).

    ``settings`` (the defaults, without a walk) is not used: the walk's own configuration is
    read from DIR.
    """
    from slipwalk.view import MeshcatServer, ViewOptions, load_walk, write_view_html

    if args.port is not None and not 1 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: a TCP port in [1, 65535]")
    try:
        options = ViewOptions(
            rate_hz=args.rate,
            force_scale=args.force_scale,
            cone_height=args.cone_height,
            follow_camera=not args.fixed_camera,
        )
    except FieldError as exc:
        raise UserError(f"{_FLAGS.get(exc.key, exc.key)} {exc.value}: {exc.allowed}") from None
    walk = load_walk(args.dir, args.config, args.overrides)
    html = Path(args.dir) / "view.html"
    window, summary = write_view_html(walk, options, html)
    print(  # noqa: T201 - the command's report
        f"wrote {html} ({summary.n_frames} frames at {summary.rate_hz:g} Hz, "
        f"{summary.duration:.2f} s of walk; opens offline in a browser)\n"
        f"force arrows {options.force_scale * 1000:g} mm/N; friction cones "
        f"{options.cone_height:g} m high, half-angle atan(mu_qp); floor mu 0 ice blue, 0.3 "
        "blue, 0.6 grey, >= 1 brown; soles green no_slip, orange tends_to_slip, red slipping "
        "(legend in the view)"
    )
    if args.no_serve:
        return 0
    with MeshcatServer(args.port) as server:
        window.forward(server)
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            print(f"meshcat viewer: {server.web_url}  (Ctrl-C to stop)", flush=True)  # noqa: T201
            if args.open:
                import webbrowser

                if not webbrowser.open(server.web_url, new=2):
                    logger.warning("no web browser found; open %s yourself", server.web_url)
            while server.alive:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return 0
        finally:
            signal.signal(signal.SIGTERM, previous)
    raise UserError("the meshcat server stopped")


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends the serving like Ctrl-C does (the server subprocess is stopped)."""
    raise KeyboardInterrupt
