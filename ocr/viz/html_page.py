"""The standalone page of an HTML recording: meshcat's viewer bundle and the recorded commands,
each mesh file embedded once however many objects draw it."""

from __future__ import annotations

import base64
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ocr.exceptions import VisualizationError
from ocr.viz.scene import require_meshcat

if TYPE_CHECKING:
    from ocr.viz.recording import RecordingWindow

__all__ = ["build_html"]

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var meshes = {meshes};  // each mesh file once; objects name them "ocr-mesh:INDEX"
  var decoded = {{}};
  function mesh(i) {{
    if (!(i in decoded)) {{
      var text = atob(meshes[i][1]);
      var bytes = new Uint8Array(text.length);
      for (var j = 0; j < text.length; j++) {{ bytes[j] = text.charCodeAt(j); }}
      decoded[i] = meshes[i][0] == "text" ? new TextDecoder("utf-8").decode(bytes) : bytes;
    }}
    return decoded[i];
  }}
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    if (cmd.type == "set_object" && cmd.object && cmd.object.geometries) {{
      cmd.object.geometries.forEach(function (g) {{
        if (typeof g.data == "string" && g.data.indexOf("ocr-mesh:") == 0) {{
          g.data = mesh(parseInt(g.data.slice(9), 10));
        }}
      }});
    }}
    handle(cmd);
  }};
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) {{ bytes[j] = text.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def build_html(window: RecordingWindow, title: str = "ocr") -> str:
    """A self-contained HTML page replaying a recorded scene with meshcat's viewer bundle."""
    mc = require_meshcat()
    bundle_path = Path(str(mc.__file__)).parent / "viewer" / "dist" / "main.min.js"
    try:
        bundle = bundle_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise VisualizationError(f"meshcat's viewer bundle {bundle_path} cannot be read "
                                 f"({exc.strerror}); reinstall meshcat") from None
    table = _MeshTable()
    commands = json.dumps([base64.b64encode(table.share(c)).decode("ascii")
                           for c in window.commands()])
    safe_title = title.replace("&", "&amp;").replace("<", "&lt;")
    return _PAGE.format(title=safe_title, bundle=bundle, commands=commands,
                        meshes=json.dumps(table.meshes))


class _MeshTable:
    """Mesh files embedded once in a recording, however many objects draw them: a
    ``set_object`` command's mesh data is replaced by ``"ocr-mesh:INDEX"``, which the page
    resolves before meshcat parses the object."""

    _MIN = 1024  # [bytes]: smaller data stays in its command

    def __init__(self) -> None:
        import umsgpack

        self._umsgpack = umsgpack
        self.meshes: list[tuple[str, str]] = []  # ("bytes" or "text", base64)
        self._index: dict[tuple[str, str], int] = {}

    def share(self, packed: bytes) -> bytes:
        """The command with its mesh data moved to the table (others unchanged)."""
        if b"_meshfile" not in packed:
            return packed
        data = self._umsgpack.unpackb(packed)
        if not isinstance(data, dict) or data.get("type") != "set_object":
            return packed
        changed = False
        for geometry in data.get("object", {}).get("geometries", []):
            content = geometry.get("data")
            kind = "text" if isinstance(content, str) else "bytes"
            raw = content.encode("utf-8") if kind == "text" else getattr(content, "data", None)
            if geometry.get("type") != "_meshfile" or not isinstance(raw, bytes) \
                    or len(raw) < self._MIN:
                continue
            key = (kind, hashlib.sha256(raw).hexdigest())
            if key not in self._index:
                self._index[key] = len(self.meshes)
                self.meshes.append((kind, base64.b64encode(raw).decode("ascii")))
            geometry["data"] = f"ocr-mesh:{self._index[key]}"
            changed = True
        return self._umsgpack.packb(data) if changed else packed
