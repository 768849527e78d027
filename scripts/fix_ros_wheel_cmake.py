"""Point the ROS message wheels' exported CMake include dirs at this venv.

The wheels were built elsewhere, and their ``*__rosidl_generator_pyExport.cmake`` files name that machine's
Python and NumPy include directories. CMake then refuses any interface package that depends on their
messages ("includes non-existent path"). Rewriting the two paths fixes it; pip restores the broken
files on every reinstall, so the set-up runs this after each install.
"""

import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_MACHINE_PATHS = re.compile(
    r"/opt/python/cp\d+-cp\d+/(include/python[\d.]+|lib/python[\d.]+/site-packages/numpy/_core/include)")


def local_path(match: re.Match) -> str:
    return sysconfig.get_paths()["include"] if match.group(1).startswith("include") else numpy.get_include()


def main() -> int:
    fixed = 0
    for export in Path(sys.prefix, "share").glob("*/cmake/*__rosidl_generator_pyExport.cmake"):
        text = export.read_text()
        patched = BUILD_MACHINE_PATHS.sub(local_path, text)
        if patched != text:
            export.write_text(patched)
            fixed += 1
    print(f"fixed the include paths of {fixed} ROS message CMake exports", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
