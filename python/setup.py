"""Builds libdpp.so from the dpp source tree this package sits in (with
CMake, as the top-level README does) and puts it inside the package, so
that the wheel needs nothing of dpp's installed.  With DPP_LIBRARY set to
an installed libdpp.so, nothing is built and that library is used."""
import os
import re
import shutil
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.dist import Distribution

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(here)


def version():
    header = open(os.path.join(root, "runtime", "include", "dpp.h")).read()
    return ".".join(re.search(rf"#define DPP_VERSION_{p} (\d+)", header).group(1) for p in ("MAJOR", "MINOR", "PATCH"))


class BuildWithLibrary(build_py):
    def run(self):
        super().run()
        # the renderers' programs, for dpp.render
        programs = os.path.join(self.build_lib, "dpp", "renderers")
        os.makedirs(programs, exist_ok=True)
        for name in ("render.dpp", "procedural.dpp"):
            shutil.copyfile(os.path.join(root, "renderers", name), os.path.join(programs, name))
        if os.environ.get("DPP_LIBRARY"):
            return
        build = os.path.join(root, "build-python")
        generator = ["-G", "Ninja"] if shutil.which("ninja") else []
        subprocess.check_call(["cmake", "-S", root, "-B", build, "-DCMAKE_BUILD_TYPE=Release", "-DDPP_TESTS=OFF",
                               *generator])
        subprocess.check_call(["cmake", "--build", build, "--target", "dpp"])
        library = os.path.realpath(os.path.join(build, "runtime", "libdpp.so"))
        target = os.path.join(self.build_lib, "dpp")
        os.makedirs(target, exist_ok=True)
        shutil.copyfile(library, os.path.join(target, "libdpp.so.0"))


class BinaryDistribution(Distribution):
    def has_ext_modules(self):
        return True  # a platform wheel: it holds libdpp.so


setup(version=version(), cmdclass={"build_py": BuildWithLibrary}, distclass=BinaryDistribution)
