"""``python -m maglab.ui --attach HOST:PORT --folder DIR [--host H] [--port P]``: serve the
page for one run that is already going (what ``maglab rig run --ui`` starts, in a process of
its own beside the loop's). Prints the page's URL as its first line. It keeps serving after
the run has ended (its files, its report) until it is terminated, or its parent process (the
``rig run``) is gone."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from maglab.errors import MaglabError


def _end_with_parent() -> None:
    """SIGTERM to this process (uvicorn's orderly shutdown) once its parent has gone."""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="maglab-ui-parent", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m maglab.ui")
    parser.add_argument("--attach", required=True, help="control endpoint HOST:PORT of the run")
    parser.add_argument("--folder", required=True, help="the run's recording folder")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--label", default="", help="what the run runs, for the runs table")
    args = parser.parse_args(argv)
    # the page reads the run's ring (maglab.rig.shared_ring): imported before the URL is
    # printed, that is before the loop starts, not while it runs
    import maglab.rig.shared_ring  # noqa: F401
    from maglab.ui import RunManager, serve

    _end_with_parent()
    try:
        manager = RunManager(args.folder)
        info = manager.attach(args.attach, args.folder,
                              settings={"run": args.label} if args.label else None)
        serve(manager, host=args.host, port=args.port, launch=False, attach_run=info.run_id,
              announce=lambda url: print(url, flush=True))
    except MaglabError as exc:
        print(f"maglab ui: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
