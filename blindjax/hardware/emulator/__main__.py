"""The emulator's command line: `python -m blindjax.hardware.emulator`."""

from __future__ import annotations

import argparse
import sys
import time

from blindjax.hardware.emulator.config import EmulatorConfig
from blindjax.hardware.emulator.controller import ControllerEmulator
from blindjax.hardware.scene import load_scene


def main(argv=None):
    """`python -m blindjax.hardware.emulator [scene=NAME_OR_PATH] [host=127.0.0.1]` (key=value,
    as the runner's overrides; --scene/--host also work). Serves until Ctrl-C."""
    argv = sys.argv[1:] if argv is None else argv
    args = [f"--{a}" if "=" in a and not a.startswith("-") else a for a in argv]
    ap = argparse.ArgumentParser(description="loopback UR controller emulator")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--scene", default=None, help="scene YAML (blindjax.hardware.scene)")
    ns = ap.parse_args(args)
    try:
        scene = load_scene(ns.scene) if ns.scene else None
        cfg = EmulatorConfig(host=ns.host, **({"q_start": scene.q_start, "tool": scene.tool} if scene else {}))
        emu = ControllerEmulator(cfg, boxes=scene.emulator_boxes() if scene else ()).start()
    except (OSError, ValueError) as err:  # a port in use, a bad scene or host: one line
        sys.exit(f"emulator: {err}")
    print(f"controller emulator on {ns.host}: RTDE 30004, dashboard 29999, script 30003"
          f"{'; scene ' + ns.scene if scene else ''}; Ctrl-C stops", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        emu.stop()


if __name__ == "__main__":
    main()
