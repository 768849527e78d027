"""Where a Rerun recording goes, chosen one way for every front end: the ``--rerun-*`` options of ``experiment``
and ``stack``, and the parameters of the ``rerun_viz`` node."""

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from uav_grid_sim.settings import Setting


@dataclass(frozen=True)
class RerunSink:
    """Where a recording goes: exactly one of an .rrd file, a spawned viewer, a running viewer's URL, or a gRPC
    server on loopback with a web viewer for a browser. Not ``rr.script_setup``: it spawns a viewer by
    default, opens a browser when serving and logs to the global recording."""

    save: str = None
    spawn: bool = False
    connect: str = None
    serve: bool = False

    def __post_init__(self):
        if sum((self.save is not None, self.spawn, self.connect is not None, self.serve)) != 1:
            raise ValueError("choose exactly one Rerun sink: save, spawn, connect or serve")

    @classmethod
    def from_parameters(cls, save: str, spawn: bool, connect: str, serve: bool) -> "RerunSink":
        """rerun_viz's parameters: ``spawn``, ``connect`` or ``serve`` if set, else ``save`` (a path)."""
        if spawn or connect or serve:
            return cls(spawn=True) if spawn else cls(connect=connect) if connect else cls(serve=True)
        if not save:
            raise ValueError("rerun_viz: no sink: set save to a file path, or spawn, connect or serve")
        return cls(save=save)

    def parameters(self) -> list:
        """The ``-p`` options that give rerun_viz this sink."""
        if self.save is not None:
            return ["-p", f"save:={Path(self.save).resolve()}"]
        return ["-p", "spawn:=true" if self.spawn else f"connect:={self.connect}" if self.connect else "serve:=true"]

    def roll_over(self, recording, blueprint) -> Path:
        """An .rrd file that has grown too big: what it holds is moved to ``<name>.1.rrd`` (replacing an older one)
        and the recording goes on in a new file at the same path, which the caller fills with the run's static
        parts again; returns where the earlier part went."""
        recording.flush()
        path = Path(self.save)
        earlier = path.with_name(f"{path.stem}.1{path.suffix or '.rrd'}")
        os.replace(path, earlier)             # the old sink writes what it still holds into the moved file
        recording.save(str(path), default_blueprint=blueprint)
        return earlier

    def open(self):
        """A ``rerun.RecordingStream`` sending to this sink, with the view's default layout."""
        import rerun as rr  # the viewer's SDK only once a view is asked for

        from collision_learner.view.rerun_view import APPLICATION_ID, default_blueprint
        recording = rr.RecordingStream(APPLICATION_ID)
        blueprint = default_blueprint()
        if self.save is not None:
            recording.save(self.save, default_blueprint=blueprint)
        elif self.spawn:
            recording.spawn(default_blueprint=blueprint)
        elif self.connect is not None:
            recording.connect_grpc(self.connect, default_blueprint=blueprint)
        else:
            url = recording.serve_grpc(default_blueprint=blueprint)
            rr.serve_web_viewer(open_browser=False, connect_to=url)     # loopback; prints the page's address
            print(f"rerun: serving {url} (rerun {url}) and a web viewer on http://127.0.0.1:9090", flush=True)
        return recording


def _new_file(text: str) -> str:
    """A file path whose folder exists and can be written."""
    folder = Path(text).resolve().parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: no writable folder {str(folder)!r}")
    return text


SAVE = Setting("save", "rerun_run.rrd", "record the run to this .rrd file (when no other sink is set); open it with: "
               "rerun PATH", flag="--rerun-save")
SPAWN = Setting("spawn", False, "spawn a Rerun viewer and stream to it", flag="--rerun-spawn")
CONNECT = Setting("connect", "", "stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
                  flag="--rerun-connect")
SERVE = Setting("serve", False, "serve the recording on loopback over gRPC and log its URL (for rerun or a browser)",
                flag="--rerun-serve")
SINK_SETTINGS = (SAVE, SPAWN, CONNECT, SERVE)      # rerun_viz's parameters, the --rerun-* options
# A stack that runs for hours records about 8 MB a minute (every step's pose, rays, readings and veto).
SAVE_LIMIT = Setting("save_limit_mb", 200.0, "megabytes at which the .rrd file rolls over: what it holds moves to "
                     "NAME.1.rrd (replacing an older one) and a new file begins with the map and the collisions so "
                     "far, so the recording takes at most twice this on disk; 0: no limit", low=0.0, high=1e6)


def add_sink_options(parser, title: str, view_by_default: bool = False) -> None:
    """``--rerun-save/--rerun-spawn/--rerun-connect/--rerun-serve``, one at most; with ``view_by_default`` the view
    is on by default, saving to SAVE's default, and ``--no-rerun`` turns it off."""
    group = parser.add_argument_group(title).add_mutually_exclusive_group()
    group.add_argument(SAVE.option, dest=SAVE.name, metavar="PATH", default=SAVE.default if view_by_default else None,
                       type=_new_file, help=SAVE.description)
    for flag in (SPAWN, SERVE):
        group.add_argument(flag.option, dest=flag.name, action="store_true", help=flag.description)
    group.add_argument(CONNECT.option, dest=CONNECT.name, metavar="URL", help=CONNECT.description)
    if view_by_default:
        group.add_argument("--no-rerun", action="store_true", help="no live view")


def sink_of(arguments) -> "RerunSink | None":
    """The sink the options of ``add_sink_options`` chose, or None for no view."""
    if getattr(arguments, "no_rerun", False):
        return None
    if arguments.spawn:
        return RerunSink(spawn=True)
    if arguments.connect:
        return RerunSink(connect=arguments.connect)
    if arguments.serve:
        return RerunSink(serve=True)
    return RerunSink(save=arguments.save) if arguments.save else None
