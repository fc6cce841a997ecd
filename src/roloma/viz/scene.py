"""Where meshcat commands go: an in-process recorder (static HTML) or a live meshcat server.

A meshcat ``Visualizer`` talks to a *window* that has ``send(command)``. meshcat's own
window forwards every command over ZMQ to a server subprocess (``meshcat-server``), which
keeps the scene tree and, on ``static_html()``, packs the tree and the viewer's JavaScript
into one HTML file. :class:`SceneRecorder` is a window that keeps the same tree in this
process, with the server's rules for each command, and writes the same HTML: no subprocess,
no ports, nothing to clean up, and it works headless. (``tests/test_viz_animation.py``
checks that a real server's ``static_html()`` gives the same commands.)

:func:`live_server` starts a real server for ``--live`` and always terminates it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from .errors import VizError, require_meshcat


class SceneRecorder:
    """A meshcat window that records the scene tree in memory (see the module docstring)."""

    web_url = ""
    server_proc = None

    def __init__(self) -> None:
        require_meshcat()
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.commands_sent = 0

    def send(self, command: Any) -> None:
        """Apply one meshcat command (anything with ``lower()``) to the tree, as the server does."""
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        self.commands_sent += 1
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise VizError(f"meshcat command {kind!r} is not supported by the scene recorder")

    def commands(self) -> list[bytes]:
        """The packed commands that rebuild the scene, in the server's order."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                out.append(node.animation)
        return out

    def get_scene(self) -> str:
        """The scene as one self-contained HTML page (what ``Visualizer.static_html()`` returns)."""
        import warnings

        with warnings.catch_warnings():  # the server module imports a deprecated pyzmq ioloop
            warnings.simplefilter("ignore", DeprecationWarning)
            from meshcat.servers import zmqserver

        with open(f"{zmqserver.VIEWER_ROOT}/main.min.js", encoding="utf-8") as fh:
            main_js = fh.read()
        drawing = "".join(zmqserver.create_command(c) for c in self.commands())
        return _PAGE.format(mainminjs=main_js, commands=drawing)

    def close(self) -> None:
        """Nothing to release (no server)."""


#: The page layout of meshcat's server (``meshcat.servers.zmqserver``, ``get_scene``).
_PAGE = """
<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {mainminjs}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
            {commands}
        </script>
         <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


def recording_visualizer():  # noqa: ANN201 - meshcat.Visualizer
    """A ``meshcat.Visualizer`` drawing into a fresh :class:`SceneRecorder`."""
    meshcat = require_meshcat()
    return meshcat.Visualizer(window=SceneRecorder())


@contextlib.contextmanager
def live_server() -> Iterator[Any]:
    """A ``meshcat.Visualizer`` with its own server subprocess, terminated on exit.

    meshcat registers an ``atexit`` kill, which does not run if the interpreter is killed;
    here the process is terminated (then killed after 5 s) as soon as the block ends, and
    the ZMQ socket is closed.
    """
    meshcat = require_meshcat()
    vis = meshcat.Visualizer()
    proc = vis.window.server_proc
    try:
        yield vis
    finally:
        stop_server(vis)
        if proc is not None and proc.poll() is None:  # pragma: no cover - stop_server waits
            proc.kill()


def stop_server(vis: Any) -> None:
    """Terminate the server subprocess of meshcat visualizer ``vis`` and close its socket."""
    import subprocess

    window = vis.window
    proc = getattr(window, "server_proc", None)
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
