"""Rewrite the build machine's include paths in the ROS wheels' exported CMake files (venv path of setup).

The wheels' `export_*__rosidl_generator_pyExport.cmake` files under <venv>/share name
`/opt/python/cp3XX-cp3XX/include/python3.X` and `.../site-packages/numpy/_core/include` of the machine
they were built on; CMake then stops with "Imported target ... includes non-existent path". This points
them at this venv interpreter's include directory and numpy's. Idempotent, touches only files under the
given venv, writes a file only if its text changes.

Usage: python scripts/fix_wheel_cmake.py <venv>
"""
from __future__ import annotations

import pathlib
import re
import sys
import sysconfig


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: fix_wheel_cmake.py <venv>", file=sys.stderr)
        return 2
    venv = pathlib.Path(argv[0]).resolve()
    import numpy  # the venv's numpy: its headers are what the generated C extension compiles against

    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    # numpy first: its path also starts with /opt/python/cpXY-cpXY/.
    rules = [
        (re.compile(r"/opt/python/cp\d+-cp\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include"), np_inc),
        (re.compile(r"/opt/python/cp\d+-cp\d+/include/python3\.\d+"), py_inc),
    ]
    changed = 0
    for path in sorted((venv / "share").glob("*/cmake/*.cmake")):
        text = path.read_text()
        if "/opt/python/" not in text:
            continue
        new = text
        for pattern, repl in rules:
            new = pattern.sub(lambda _m, r=repl: r, new)
        if new != text:
            path.write_text(new)
            changed += 1
    left = [str(p) for p in (venv / "share").glob("*/cmake/*.cmake") if "/opt/python/" in p.read_text()]
    print(f"fix_wheel_cmake: rewrote {changed} file(s); python include {py_inc}; numpy include {np_inc}")
    if left:
        print("fix_wheel_cmake: unknown /opt/python paths remain in: " + ", ".join(left), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
