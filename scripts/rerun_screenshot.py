"""Regenerates docs/rerun_view.png: a 10-iteration in-process run, recorded, opened in a headless viewer. With
--world, the pictures of the new worlds instead: docs/rerun_movers.png, rerun_sensors.png and rerun_noise.png.

Needs a Vulkan driver for the headless viewer (Debian: apt-get install mesa-vulkan-drivers).
Run: .venv/bin/python scripts/rerun_screenshot.py [--out docs/rerun_view.png] [--world movers|sensors|noise]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

from rerun.experimental import ViewerClient

from collision_learner.experiment.command import main as experiment

ROOT = Path(__file__).resolve().parent.parent
SETTLE_SECONDS = 3     # the views finish loading and laying out after open() returns
# experiment's options for each new world (docs/worlds.md)
WORLDS = {"movers": ["--movers", "8", "--mover-kinds", "random,patrol,bounce"],
          "sensors": ["--movers", "4", "--mover-kinds", "patrol,bounce", "--sensors=-90,-45,0,45,90"],
          "noise": ["--sensors=-45,0,45", "--noise-sigma", "1.0", "--dropout", "0.05", "--spurious", "0.05"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", help="the picture (default docs/rerun_view.png, or docs/rerun_<world>.png)")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--world", choices=sorted(WORLDS), help="one of the new worlds instead of the paper's")
    options = parser.parse_args()
    out = options.out or str(ROOT / "docs" / (f"rerun_{options.world}.png" if options.world else "rerun_view.png"))
    with tempfile.TemporaryDirectory() as folder:
        recording = Path(folder) / "run.rrd"
        experiment(["--trials", "1", "--iterations", str(options.iterations), "--eval-steps", "0",
                    "--out", str(Path(folder) / "out"), "--rerun-save", str(recording),
                    *WORLDS.get(options.world, [])])
        viewer = ViewerClient.spawn(headless=True, hide_welcome_screen=True,   # the venv's viewer
                                    executable_path=str(Path(sys.executable).parent / "rerun"))
        try:
            viewer.open(str(recording))
            time.sleep(SETTLE_SECONDS)
            viewer.save_screenshot(out)
        finally:
            viewer.quit()
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
