"""A meshcat window kept in memory, and the offline HTML file it writes.

``meshcat.Visualizer(window=SceneRecorder())`` takes the same commands as a live server's window
(Pinocchio's ``MeshcatVisualizer`` draws through it unchanged) but keeps them in a scene tree, as
meshcat's server does, instead of sending them over ZeroMQ: no process, no port.  ``static_html``
is meshcat's own static export (its server's ``get_scene``: the viewer's JavaScript inlined and
every command replayed from a base64 ``data:`` URL), so the file opens from disk with no server and
no network.
"""

from __future__ import annotations

import base64
import importlib.resources

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk


def _viewer_javascript() -> str:
    return (importlib.resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


class SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that records the scene (see the module docstring)."""

    web_url = None

    def __init__(self) -> None:
        self.tree = SceneTree()

    def send(self, command) -> None:
        """Apply one command to the tree as meshcat's server does (``ZMQWebSocketBridge.handle_zmq``)."""
        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """The packed commands in the order a viewer replays them (meshcat's ``send_scene``)."""
        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                out.append(node.animation)
        return out

    def static_html(self, title: str = "cspine view") -> str:
        """The scene as one self-contained HTML page: meshcat's static export, except that the
        commands are decoded in order and at once (meshcat's ``fetch`` of each ``data:`` URL may
        resolve out of order, and an animation bound before its objects exist animates nothing);
        ``window.cspine_ready`` is true once they are all applied."""
        replay = "".join('replay("{}");\n'.format(base64.b64encode(c).decode("ascii")) for c in self.commands())
        return ("<!DOCTYPE html>\n<html>\n<head><meta charset=utf-8><title>" + title + "</title></head>\n<body>\n"
                '<div id="meshcat-pane"></div>\n<script>\n' + _viewer_javascript() + "\n</script>\n<script>\n"
                'var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));\n'
                "function replay(text) {\n  const bytes = atob(text), data = new Uint8Array(bytes.length);\n"
                "  for (let i = 0; i < bytes.length; i++) data[i] = bytes.charCodeAt(i);\n"
                "  viewer.handle_command_bytearray(data);\n}\n" + replay +
                "window.cspine_ready = true;\n</script>\n"
                "<style>body {margin: 0;} #meshcat-pane {width: 100vw; height: 100vh; overflow: hidden;}</style>\n"
                "</body>\n</html>\n")


def meshcat_visualizer(window: SceneRecorder) -> meshcat.Visualizer:
    """A meshcat Visualizer drawing into ``window`` (a :class:`SceneRecorder`)."""
    return meshcat.Visualizer(window=window)
