"""Build of the optional C extensions (all metadata lives in pyproject.toml).

`pip install -e .` (or a wheel build) compiles with the system C compiler:
- sim_envs/_impedance.c, the substep loop of the impedance controller (see sim_envs/native_controller.py);
  it includes only Python.h, no MuJoCo header, and links nothing but Python;
- lerobot_seq2seq/_planner.c, the batch-1 greedy planner (see lerobot_seq2seq/planner.py).
Both are optional: without a compiler (or with a failing build) setuptools prints the error and the install
still succeeds; the package then runs the Python/PyTorch versions and warns once how to build the fast path.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildExt(build_ext):
    """Adds -ffp-contract=off where the compiler understands it (gcc, clang): no fused multiply-adds, so
    the compiled law rounds like numpy's arithmetic (aarch64 compilers fuse by default)."""

    def build_extensions(self) -> None:
        if self.compiler.compiler_type != "msvc":
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
        super().build_extensions()


SOURCE = "sim_envs/_impedance.c"
# The build records its source's hash: sim_envs.native_controller refuses a build older than the source.
SOURCE_SHA256 = hashlib.sha256((Path(__file__).parent / SOURCE).read_bytes()).hexdigest()

setup(
    ext_modules=[
        Extension(
            "sim_envs._impedance",
            [SOURCE],
            define_macros=[("S2S_SOURCE_SHA256", f'"{SOURCE_SHA256}"')],
            optional=True,
        ),
        # The compiled batch-1 planner (lerobot_seq2seq/planner.py); optional like the controller.
        Extension("lerobot_seq2seq._planner", ["lerobot_seq2seq/_planner.c"], optional=True),
    ],
    cmdclass={"build_ext": BuildExt},
)
