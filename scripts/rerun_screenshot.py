"""Regenerates docs/rerun_view.png: a 10-iteration in-process run, recorded, opened in a headless viewer.

Needs a Vulkan driver for the headless viewer (Debian: apt-get install mesa-vulkan-drivers).
Run: .venv/bin/python scripts/rerun_screenshot.py [--out docs/rerun_view.png]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

from rerun.experimental import ViewerClient

from collision_learner.experiment import main as experiment

ROOT = Path(__file__).resolve().parent.parent
SETTLE_SECONDS = 3     # the views finish loading and laying out after open() returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(ROOT / "docs" / "rerun_view.png"))
    parser.add_argument("--iterations", type=int, default=10)
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        recording = Path(folder) / "run.rrd"
        experiment(["--trials", "1", "--iterations", str(options.iterations), "--eval-steps", "0",
                    "--out", folder, "--rerun-save", str(recording)])
        viewer = ViewerClient.spawn(headless=True, hide_welcome_screen=True,   # the venv's viewer
                                    executable_path=str(Path(sys.executable).parent / "rerun"))
        try:
            viewer.open(str(recording))
            time.sleep(SETTLE_SECONDS)
            viewer.save_screenshot(options.out)
        finally:
            viewer.quit()
    print(f"wrote {options.out}")


if __name__ == "__main__":
    main()
