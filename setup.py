"""The build steps pyproject.toml cannot declare (docs/architecture.md, "Packaging").

- **The firmware's C core** for the in-process sim board, built when the package is built
  or installed (``pip install``, ``pip wheel``, ``pip install -e``), into
  ``hoseprint/drive/sim/native/libhpcore.so`` (loaded with ctypes; it is not a Python extension
  module and does not link to Python), with the Makefile's own flags: both read them from
  ``firmware/host_flags.mk``. Nothing is compiled at run time.
- **The example job files** (``examples/``), which the demo plans, copied into the package
  (``hoseprint/examples``) so that an installed hoseprint runs its demo without a checkout.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
CORE = "firmware/core"
LIB_NAME = "libhpcore.so"


def host_flags(path: Path = HERE / "firmware" / "host_flags.mk") -> dict[str, list[str]]:
    """The ``NAME := value`` lines of ``firmware/host_flags.mk``, each value split as make
    passes it to the shell."""
    out = {}
    for line in path.read_text().splitlines():
        m = re.fullmatch(r"\s*([A-Z_]+)\s*:=\s*(.*?)\s*", line)
        if m:
            out[m.group(1)] = shlex.split(m.group(2))
    return out


class BuildCore(build_ext):
    """Build the C core as a plain shared library, with the Makefile's flags exactly."""

    def get_ext_filename(self, fullname: str) -> str:
        return os.path.join(*fullname.split(".")[:-1], LIB_NAME)

    def build_extension(self, ext: Extension) -> None:
        flags = host_flags()
        cc = os.environ.get("FW_CC") or os.environ.get("CC") or "gcc"
        if shutil.which(cc) is None:
            raise SystemExit(f"hoseprint: building the firmware's C core needs a C compiler, "
                             f"and {cc!r} was not found (apt-get install gcc)")
        out = Path(self.get_ext_fullpath(ext.name))
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = [cc, *flags["FW_CFLAGS"], *flags["FW_LIB_FLAGS"], f"-I{CORE}", *ext.sources,
               "-o", str(out)]
        print(" ".join(cmd))
        subprocess.run(cmd, check=True, cwd=HERE)

    def copy_extensions_to_source(self) -> None:
        # an editable install copies the library into the source tree, whose native/ folder
        # a fresh checkout does not have (it holds only the built file, which git ignores)
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            package = ".".join(self.get_ext_fullname(ext.name).split(".")[:-1])
            Path(build_py.get_package_dir(package)).mkdir(parents=True, exist_ok=True)
        super().copy_extensions_to_source()


class BuildPyWithExamples(build_py):
    """build_py, and the example files into ``hoseprint/examples``."""

    def run(self) -> None:
        super().run()
        dest = Path(self.build_lib) / "hoseprint" / "examples"
        dest.mkdir(parents=True, exist_ok=True)
        for f in sorted((HERE / "examples").iterdir()):
            if f.is_file() and f.suffix in (".toml", ".gcode", ".csv"):
                shutil.copy2(f, dest / f.name)


setup(
    ext_modules=[Extension("hoseprint.drive.sim.native.libhpcore",
                           sources=sorted(f"{CORE}/{p.name}"
                                          for p in (HERE / CORE).glob("*.c")))],
    cmdclass={"build_ext": BuildCore, "build_py": BuildPyWithExamples},
)
