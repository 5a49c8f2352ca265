"""Builds csrc/ompl_extra.cpp: four of OMPL's planners the ompl wheel does not bind (see csrc/README.md).

Everything else about the package is in pyproject.toml. The extension is optional, built one of two ways:

* ``debian`` (the default): Debian's OMPL 1.5.2 is fetched with ``apt-get download`` (``libompl-dev``,
  ``libompl16`` and the Boost, Eigen, ODE and libccd packages they need; downloaded, unpacked with
  ``dpkg -x`` into the build folder, never installed), the shim is compiled against its headers and
  linked to its ``libompl.so.16``, and that library with the runtime libraries it needs is copied into
  ``ttrobot/planning/_ompl152/`` beside the shim (found there through the shim's ``$ORIGIN`` rpath);
* ``wheel``: when ``OMPL_INCLUDE_DIR`` names a folder of OMPL 2.0.1's installed headers, compiled against
  them and left unlinked, to run the wheel's own ``libompl.so``.

Either way ``ttrobot/planning/_ompl_extra_build.json`` records what was built, or why nothing was (no
``apt-get``, no package lists, no network, no C++ compiler): the install goes on, and the four planners
are then reported as unavailable with that reason. ``TTROBOT_OMPL_EXTRA=0`` skips the shim.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# Debian bookworm's OMPL and what its libompl16 needs at run time / its headers need at build time
DEBIAN_PACKAGES = ("libompl-dev", "libompl16", "libboost1.74-dev", "libeigen3-dev", "libboost-serialization1.74.0",
                   "libboost-filesystem1.74.0", "libode8", "libccd2")
# the runtime libraries copied beside the shim: libompl.so.16 and what it needs that a bare Debian lacks
RUNTIME_LIBS = ("libompl.so.16", "libode.so.8", "libccd.so.2", "libboost_serialization.so.1.74.0",
                "libboost_filesystem.so.1.74.0")
LIB_FOLDER = "_ompl152"
NOTE = "_ompl_extra_build.json"
EXT = "ttrobot.planning._ompl_extra"
COMMON_ARGS = ["-std=c++17", "-O2", "-w", "-fvisibility=hidden", "-fvisibility-inlines-hidden"]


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


def _run(cmd: list[str], cwd: Path) -> str:
    """Run ``cmd``; '' on success, else a one-line reason."""
    try:
        out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"`{' '.join(cmd[:2])}` could not run: {e}"
    if out.returncode != 0:
        lines = [ln for ln in (out.stderr + out.stdout).splitlines() if ln.strip() and not ln.startswith("W:")]
        return f"`{' '.join(cmd[:2])}` failed ({out.returncode}): {' / '.join(lines[-3:])}"
    return ""


def fetch_debian_ompl(root: Path) -> tuple[Path, str]:
    """Download Debian's OMPL packages into ``root`` and unpack them; returns (the unpacked /usr, '') or (_, why not)."""
    if not shutil.which("apt-get") or not shutil.which("dpkg"):
        return root, "no apt-get/dpkg here (not a Debian system): Debian's OMPL 1.5.2 cannot be fetched"
    debs = root / "debs"
    if debs.exists():
        shutil.rmtree(debs)
    debs.mkdir(parents=True)
    why = _run(["apt-get", "download", "-q", *DEBIAN_PACKAGES], debs)
    if why and os.geteuid() == 0:  # a fresh machine may have no package lists yet: read them once and retry
        print("ttrobot: apt-get download failed; running apt-get update once", flush=True)
        _run(["apt-get", "update", "-q"], debs)
        why = _run(["apt-get", "download", "-q", *DEBIAN_PACKAGES], debs)
    if why:
        return root, why
    unpacked = root / "root"
    if unpacked.exists():
        shutil.rmtree(unpacked)
    for deb in sorted(debs.glob("*.deb")):
        why = _run(["dpkg", "-x", str(deb), str(unpacked)], debs)
        if why:
            return root, why
    return unpacked / "usr", ""


def _fill(ext: Extension, **kw: list[str]) -> Extension:
    """The finalized placeholder extension, given the shim's real build settings."""
    ext.language = "c++"
    for k, v in kw.items():
        setattr(ext, k, v)
    return ext


class BuildShim(build_ext):
    """build_ext that fetches what the shim needs first, and records what it built or why it did not."""

    def run(self) -> None:
        t0 = time.monotonic()
        note: dict[str, object] = {}
        ext = next(e for e in self.extensions if e.name == EXT)  # the placeholder, finalized: filled in below
        self.extensions = [e for e in self.extensions if e.name != EXT]
        ompl_2 = os.environ.get("OMPL_INCLUDE_DIR", "")
        libs: list[Path] = []
        key = self._key(ompl_2)
        if self._up_to_date(key):  # an editable install done again (make test after make run): keep the shim built
            print("ttrobot: OMPL shim: up to date, kept", flush=True)
            super().run()
            return
        if os.environ.get("TTROBOT_OMPL_EXTRA", "1") == "0":
            note = {"reason": "TTROBOT_OMPL_EXTRA=0 was set at install time"}
        elif not shutil.which(os.environ.get("CXX", "g++")):
            note = {"reason": "no C++ compiler (g++) at install time"}
        elif ompl_2:
            if (Path(ompl_2) / "ompl" / "base" / "Planner.h").is_file():
                includes = [d for d in (ompl_2, _boost_include(), _include_dir("cmeel.prefix/include/eigen3")) if d]
                self.extensions.append(_fill(
                    ext, include_dirs=includes,
                    # the wheel's libompl.so was built with GCC 10 on manylinux2014: the old std::string ABI
                    extra_compile_args=[*COMMON_ARGS, "-D_GLIBCXX_USE_CXX11_ABI=0",
                                        "-DBOOST_MATH_NO_LONG_DOUBLE_MATH_FUNCTIONS"]))
                note = {"mode": "wheel", "ompl_version": "2.0.1",
                        "origin": "the ompl 2.0.1 wheel's libompl.so (the shim compiled against OMPL_INCLUDE_DIR)"}
            else:
                note = {"reason": f"OMPL_INCLUDE_DIR={ompl_2} has no ompl/base/Planner.h"}
        else:
            usr, why = fetch_debian_ompl(Path(self.build_temp).resolve() / "debian-ompl")
            found = sorted(usr.glob("lib/*/libompl.so.16")) if not why else []
            if why or not found:
                note = {"reason": why or "Debian's libompl16 unpacked without lib/*/libompl.so.16"}
            else:
                libdir = found[0].parent
                libs = [libdir / n for n in RUNTIME_LIBS]
                missing = [p.name for p in libs if not p.exists()]
                if missing:
                    note = {"reason": f"Debian's packages unpacked without {', '.join(missing)}"}
                else:
                    self.extensions.append(_fill(
                        ext, include_dirs=[str(usr / "include" / "ompl-1.5"), str(usr / "include" / "eigen3"),
                                      str(usr / "include")],
                        library_dirs=[str(libdir)], libraries=[":libompl.so.16"],
                        extra_compile_args=COMMON_ARGS,
                        # DT_RPATH (not RUNPATH): it also finds libompl.so.16's own needs (ODE, Boost) beside it
                        extra_link_args=["-Wl,--disable-new-dtags", f"-Wl,-rpath,$ORIGIN/{LIB_FOLDER}",
                                         "-Wl,--no-undefined", "-Wl,--exclude-libs,ALL"]))
                    note = {"mode": "debian", "ompl_version": "1.5.2",
                            "origin": "Debian bookworm's libompl16 1.5.2+ds1-1 (libompl.so.16, through the C shim)"}
        super().run()
        dest = self._package_folder()
        dest.mkdir(parents=True, exist_ok=True)
        built = [e for e in self.extensions if e.name == EXT]
        if built and not Path(self.get_ext_fullpath(EXT)).exists() and not self._inplace_output().exists():
            note = {"reason": "the C++ compile of csrc/ompl_extra.cpp failed (see pip's output with -v)"}
        if note.get("mode") == "debian":
            folder = dest / LIB_FOLDER
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            for p in libs:
                shutil.copy2(p.resolve(), folder / p.name)
        # the unpacked packages (190 MB, mostly Boost's headers) are needed no more
        shutil.rmtree(Path(self.build_temp).resolve() / "debian-ompl", ignore_errors=True)
        if "reason" in note:
            for old in dest.glob("_ompl_extra*.so"):
                old.unlink()
        note["build_s"] = round(time.monotonic() - t0, 1)
        note["key"] = key
        (dest / NOTE).write_text(json.dumps(note, indent=2) + "\n")
        print(f"ttrobot: OMPL shim: {note}", flush=True)

    @staticmethod
    def _key(ompl_2: str) -> str:
        """What the shim's build depends on: its source, this file, the build's settings."""
        h = hashlib.sha256()
        for f in ("csrc/ompl_extra.cpp", "setup.py"):
            h.update((Path(__file__).parent / f).read_bytes())
        for v in (ompl_2, os.environ.get("TTROBOT_OMPL_EXTRA", "1"), os.environ.get("CXX", "g++")):
            h.update(v.encode() + b"\0")
        return h.hexdigest()[:16]

    def _up_to_date(self, key: str) -> bool:
        """The editable install's source tree holds a shim built with ``key`` (and its libraries), so the build is done."""
        if not (self.inplace or getattr(self, "editable_mode", False)):
            return False
        dest = self._package_folder()
        try:
            note = json.loads((dest / NOTE).read_text())
        except (OSError, ValueError):
            return False
        if note.get("key") != key or "mode" not in note:
            return False
        return self._inplace_output().exists() and (note["mode"] != "debian" or (dest / LIB_FOLDER / RUNTIME_LIBS[0]).exists())

    def _package_folder(self) -> Path:
        """Where ttrobot/planning ends up: the source tree for an editable install, else the build folder."""
        if self.inplace or getattr(self, "editable_mode", False):
            return Path(self.get_finalized_command("build_py").get_package_dir("ttrobot.planning")).resolve()
        return Path(self.build_lib).resolve() / "ttrobot" / "planning"

    def _inplace_output(self) -> Path:
        return self._package_folder() / Path(self.get_ext_filename(EXT)).name


setup(
    # a placeholder that BuildShim replaces with the shim's real build (or drops, with the reason)
    ext_modules=[Extension(EXT, sources=["csrc/ompl_extra.cpp"], optional=True)],
    cmdclass={"build_ext": BuildShim},
)
