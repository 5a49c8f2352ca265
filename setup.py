"""Builds csrc/ompl_extra.cpp (four of OMPL's planners the ompl wheel does not bind; see csrc/README.md).

Everything else about the package is in pyproject.toml. The extension is optional: it is built only
when ``OMPL_INCLUDE_DIR`` names a folder holding OMPL 2.0.1's installed headers (``ompl/config.h``,
``ompl/base/Planner.h``, ...: the ompl wheel ships none, and ttrobot does not redistribute them); without it, or without a C++ compiler,
the install goes on and the four planners are reported as unavailable, with how to build them.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import Extension, setup


def _include_dir(rel: str) -> str:
    """The first directory ``rel`` under an entry of sys.path (where pip put a build requirement's headers)."""
    for p in sys.path:
        d = Path(p) / rel
        if d.is_dir():
            return str(d)
    return ""


def _boost_include() -> str:
    try:
        import boost_headers  # noqa: PLC0415 (a build requirement, present only while building)

        return str(boost_headers.get_include())
    except ImportError:
        return _include_dir("boost_headers/include")


_ompl = os.environ.get("OMPL_INCLUDE_DIR", "")
includes = [d for d in (_ompl, _boost_include(), _include_dir("cmeel.prefix/include/eigen3")) if d]
_have_ompl = bool(_ompl) and (Path(_ompl) / "ompl" / "base" / "Planner.h").is_file()

setup(
    ext_modules=[] if not _have_ompl else [
        Extension(
            "ttrobot.planning._ompl_extra",
            sources=["csrc/ompl_extra.cpp"],
            include_dirs=includes,
            language="c++",
            extra_compile_args=["-std=c++17", "-O2", "-D_GLIBCXX_USE_CXX11_ABI=0",
                                "-DBOOST_MATH_NO_LONG_DOUBLE_MATH_FUNCTIONS", "-w"],
            optional=True,
        )
    ]
)
