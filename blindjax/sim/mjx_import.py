"""`mujoco.mjx`, imported without its notice about the optional Warp backend.

MuJoCo-MJX prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..." to stdout
when the optional `warp` package is absent. blindjax never uses the Warp implementation (it
steps MJX's JAX one), so that notice is noise at every start; any other output of the import
is passed through.
"""

import contextlib
import io
import sys

WARP_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")

_printed = io.StringIO()
with contextlib.redirect_stdout(_printed):
    from mujoco import mjx  # noqa: E402
for _line in _printed.getvalue().splitlines():
    if not _line.startswith(WARP_NOTICES):
        print(_line, file=sys.stdout)

__all__ = ["mjx"]
