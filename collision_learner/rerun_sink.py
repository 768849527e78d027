"""Where a Rerun recording goes, chosen one way for every front end: the ``--rerun-*`` options of ``experiment``
and ``stack``, and the parameters of the ``rerun_viz`` node."""

import argparse
import os
from dataclasses import dataclass
from pathlib import Path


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

    def open(self):
        """A ``rerun.RecordingStream`` sending to this sink, with the view's default layout."""
        import rerun as rr     # the viewer's SDK only once a view is asked for

        from collision_learner.rerun_view import APPLICATION_ID, default_blueprint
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


def add_sink_options(parser, title: str, default_save: str = None) -> None:
    """``--rerun-save/--rerun-spawn/--rerun-connect/--rerun-serve``, one at most; with ``default_save`` the view
    is on by default, saving there, and ``--no-rerun`` turns it off."""
    group = parser.add_argument_group(title).add_mutually_exclusive_group()
    group.add_argument("--rerun-save", metavar="PATH", default=default_save, type=_new_file,
                       help="record the run to this .rrd file; open it with: rerun PATH")
    group.add_argument("--rerun-spawn", action="store_true", help="spawn a Rerun viewer and stream to it")
    group.add_argument("--rerun-connect", metavar="URL",
                       help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    group.add_argument("--rerun-serve", action="store_true",
                       help="serve the recording on loopback over gRPC and print its URL (for rerun or a browser)")
    if default_save is not None:
        group.add_argument("--no-rerun", action="store_true", help="no live view")


def sink_of(arguments) -> "RerunSink | None":
    """The sink the options of ``add_sink_options`` chose, or None for no view."""
    if getattr(arguments, "no_rerun", False):
        return None
    if arguments.rerun_spawn:
        return RerunSink(spawn=True)
    if arguments.rerun_connect:
        return RerunSink(connect=arguments.rerun_connect)
    if arguments.rerun_serve:
        return RerunSink(serve=True)
    return RerunSink(save=arguments.rerun_save) if arguments.rerun_save else None
