"""Builds the optional compiled loop, qsmc/_kernel.c; all other metadata is in pyproject.toml.

The extension is optional: without a C compiler the install still succeeds and qsmc flies its
Python loop (bit-identical, slower). The flags (qsmc/_build.py's FLAGS) keep the C arithmetic identical to
Python's. The build environment's MuJoCo may be another release than the one installed beside qsmc (pip
resolves build requirements on its own): then qsmc compiles the loop again at run time, once, against the
running MuJoCo's headers (qsmc/_build.py).
"""

import importlib.util
import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py


def _module(name: str):
    """qsmc/<name>.py, read without importing qsmc (which needs MuJoCo and NumPy)."""
    spec = importlib.util.spec_from_file_location(f"qsmc_{name}", Path(__file__).with_name("qsmc") / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


HERE = os.path.dirname(os.path.abspath(__file__))


def shipped_files() -> list[str]:
    """The files of the top-level folders qsmc reads (qsmc/resources.py's SHIPPED: the MJCF models/, scenarios/,
    tuned/, policies/, sweeps/), relative to the repository; a folder that is missing is an error, not an empty wheel
    (MANIFEST.in grafts them into the sdist, so that a wheel built from it has them too)."""
    out = []
    for folder, suffixes in _module("resources").SHIPPED.items():
        top = os.path.join(HERE, folder)
        if not os.path.isdir(top):
            raise SystemExit(f"qsmc: {top} is missing: a wheel without it cannot fly its scenarios")
        for base, dirs, files in os.walk(top):
            dirs.sort()
            out += [os.path.relpath(os.path.join(base, n), HERE) for n in sorted(files) if n.endswith(suffixes)]
    return out


class BuildPy(build_py):
    """Ship the shipped folders (`shipped_files`) inside the package as qsmc/<folder>/, in the same layout (no
    second copy in git)."""

    def run(self) -> None:
        super().run()
        for rel in shipped_files():
            dest = os.path.join(self.build_lib, "qsmc", rel)
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            self.copy_file(os.path.join(HERE, rel), dest)



def mujoco_include() -> list[str]:
    spec = importlib.util.find_spec("mujoco")  # the build environment's MuJoCo (pyproject build-system)
    if spec is None or not spec.submodule_search_locations:
        return []
    inc = os.path.join(spec.submodule_search_locations[0], "include")
    return [inc] if os.path.isfile(os.path.join(inc, "mujoco", "mujoco.h")) else []


def build_flags() -> list[str]:
    """qsmc/_build.py's FLAGS (the run-time build compiles with the same ones)."""
    return list(_module("_build").FLAGS)


include = mujoco_include()
flags = [] if sys.platform == "win32" else build_flags()
ext = [Extension("qsmc._kernel", ["qsmc/_kernel.c"], include_dirs=include, extra_compile_args=flags,
                 depends=["qsmc/_kernel_layout.h"],  # generated from qsmc's declarations: python -m qsmc.kernel
                 optional=True)] if include else []
if not include:
    print("qsmc: MuJoCo's headers not found: the compiled loop is not built", file=sys.stderr)
setup(ext_modules=ext, cmdclass={"build_py": BuildPy})
