"""What a non-Python host needs to load this environment's pythonfmu FMUs (``wmr-cosim host-env``).

A pythonfmu FMU's shared library loads the host's CPython (it contains no interpreter and does
not link libpython), and it finds neither the standard library nor NumPy on its own. A host
that is not itself this Python (a C program, Simulink, Dymola, OpenModelica, libcosim's
command-line tools) therefore needs:

Linux
    ``LD_PRELOAD`` = this Python's ``libpython3.X.so.1.0`` (else ``undefined symbol:
    _Py_NoneStruct``), ``PYTHONHOME`` = its installation prefix (else ``No module named
    'encodings'`` / ``'math'``), ``PYTHONPATH`` = the site-packages with NumPy (a virtual
    environment's are not found from ``PYTHONHOME``).
Windows
    the folder with ``python3.dll`` / ``python3X.dll`` first on ``PATH`` (pythonfmu issue
    #110), plus ``PYTHONHOME`` and ``PYTHONPATH`` as on Linux.
macOS
    nothing works: pythonfmu 0.7 ships no macOS binary.

For another platform than this one (``--system Windows`` on Linux) the paths of this Python
mean nothing there: the lines use that platform's syntax and layout around a placeholder for
its Python installation, which the user replaces. ``--check`` (:mod:`wmr_cosim.build.host_check`)
tests this machine instead of printing settings.

The settings are for the host's process only: run the host in a subshell or with ``env``
(``(eval "$(wmr-cosim host-env)" && exec ./my_host)``); an ``eval`` in the user's own shell
would leave libpython preloaded into every later program of that shell.

:func:`host_environment` computes the settings, :func:`format_environment` prints them as
shell lines (POSIX ``sh``, Windows ``cmd`` or ``powershell``) or JSON. The C host test runs
the lines this prints, so users and the test use the same ones.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import site
import sys
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["HostEnvironment", "format_environment", "host_environment"]

SHELLS = ("sh", "cmd", "powershell", "json")


@dataclass
class HostEnvironment:
    """Environment settings for a non-Python FMU host on one platform.

    ``variables`` holds (name, value, mode): mode ``"set"`` replaces the variable, ``"prepend"``
    puts the value in front of the variable's current list (``os.pathsep``-separated).
    ``ok`` is False when no setting can make a non-Python host work (``notes`` say why).
    """

    system: str
    python: str
    variables: list[tuple[str, str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    ok: bool = True

    def as_dict(self) -> dict[str, str]:
        """The variables as name -> value (prepend entries without the old value)."""
        return {name: value for name, value, _mode in self.variables}

    def apply(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """``base`` (default ``os.environ``) with the settings applied, e.g. for subprocess."""
        env = dict(os.environ if base is None else base)
        for name, value, mode in self.variables:
            old = env.get(name)
            sep = ";" if self.system == "Windows" else os.pathsep
            env[name] = f"{value}{sep}{old}" if mode == "prepend" and old else value
        return env


def _site_packages() -> list[str]:
    """The site-packages folders of the running environment (venv first), existing only."""
    dirs = []
    for d in [*site.getsitepackages(), sysconfig.get_paths().get("purelib", "")]:
        if d and Path(d).is_dir() and d not in dirs:
            dirs.append(d)
    if site.ENABLE_USER_SITE and site.getusersitepackages() and sys.prefix == sys.base_prefix:
        user = site.getusersitepackages()
        if Path(user).is_dir() and user not in dirs:
            dirs.append(user)
    return dirs


def libpython() -> Path | None:
    """This interpreter's shared libpython, or None if it is linked statically."""
    libdir = sysconfig.get_config_var("LIBDIR") or str(Path(sys.base_prefix) / "lib")
    names = [
        sysconfig.get_config_var("INSTSONAME"),
        sysconfig.get_config_var("LDLIBRARY"),
        f"libpython{sysconfig.get_python_version()}{sys.abiflags}.so.1.0",
        f"libpython{sysconfig.get_python_version()}{sys.abiflags}.so",
    ]
    folders = [Path(libdir), Path(sys.base_prefix) / "lib"]
    multiarch = sysconfig.get_config_var("MULTIARCH")
    if multiarch:
        folders.append(Path(libdir) / multiarch)
    for folder in folders:
        for name in names:
            if name and name.endswith((".so", ".so.1.0", ".so.1")):
                candidate = folder / name
                if candidate.is_file():
                    return candidate.resolve()
    return None


def host_environment(system: str | None = None) -> HostEnvironment:
    """The settings a non-Python host on ``system`` (default: this one) needs for this Python.

    ``system`` is a ``platform.system()`` name: ``"Linux"``, ``"Windows"`` or ``"Darwin"``.
    The values always describe the running interpreter.
    """
    system = system or platform.system()
    version = sysconfig.get_python_version()
    env = HostEnvironment(system=system, python=f"{sys.executable} (Python {version})")
    home = sys.base_prefix
    if sys.base_exec_prefix != sys.base_prefix:
        home = f"{sys.base_prefix}{os.pathsep}{sys.base_exec_prefix}"
    pythonpath = (";" if system == "Windows" else os.pathsep).join(_site_packages())
    if system == "Windows" and platform.system() != "Windows":
        # this Python's paths mean nothing on Windows: that platform's layout around a
        # placeholder for the Windows Python the host will use
        prefix = f"C:\\Python{version.replace('.', '')}"
        env.python = f"a Windows Python {version} installed in {prefix} (replace with yours)"
        env.variables.append(("PATH", prefix, "prepend"))
        env.variables.append(("PYTHONHOME", prefix, "set"))
        env.variables.append(("PYTHONPATH", f"{prefix}\\Lib\\site-packages", "set"))
        env.notes.append(
            f"the FMU's DLL loads python3.dll / python{version.replace('.', '')}.dll from PATH; "
            "it also needs the Microsoft Visual C++ 2015-2022 runtime (MSVCP140.dll, "
            "VCRUNTIME140_1.dll)"
        )
        env.notes.append(
            f"{prefix} is a placeholder: use the folder of the Windows Python (with NumPy) "
            "that the host should load"
        )
        return env
    if system == "Windows":
        env.variables.append(("PATH", sys.base_prefix, "prepend"))
        env.notes.append(
            f"the FMU's DLL loads python3.dll / python{version.replace('.', '')}.dll from PATH"
        )
    elif system == "Darwin":
        env.ok = False
        env.notes.append(
            "pythonfmu 0.7 FMUs contain no macOS binary (binaries/darwin64): no host on macOS "
            "can load them; run them on Linux or Windows"
        )
        return env  # no settings: none would help
    else:
        lib = libpython()
        if lib is None:
            env.ok = False
            env.notes.append(
                f"this Python ({sys.executable}) has no shared libpython (it was built without "
                "--enable-shared); a non-Python host needs one, e.g. pyenv with "
                "PYTHON_CONFIGURE_OPTS=--enable-shared, or the distribution's libpython package "
                "of the same version together with that Python's own site-packages"
            )
        else:
            env.variables.append(("LD_PRELOAD", str(lib), "set"))
            env.notes.append(
                "LD_PRELOAD makes libpython's symbols global: the FMU's library and NumPy's "
                "extension modules resolve against them"
            )
    env.variables.append(("PYTHONHOME", home, "set"))
    env.variables.append(("PYTHONPATH", pythonpath, "set"))
    env.notes.append(
        f"PYTHONPATH: the site-packages of {sys.prefix}, where NumPy (which the FMUs import) lives"
    )
    return env


def _quote_cmd(value: str) -> str:
    return value.replace('"', '""')


def format_environment(env: HostEnvironment, shell: str = "sh") -> str:
    """The settings as lines for ``shell`` (``sh``, ``cmd``, ``powershell``) or as JSON."""
    if shell == "json":
        return json.dumps(
            {
                "system": env.system,
                "python": env.python,
                "ok": env.ok,
                "variables": [{"name": n, "value": v, "mode": m} for n, v, m in env.variables],
                "notes": env.notes,
            },
            indent=2,
        )
    lines = []
    comment = {"sh": "#", "cmd": "rem", "powershell": "#"}[shell]
    lines.append(f"{comment} pythonfmu FMUs in a non-Python host on {env.system}, {env.python}")
    for note in env.notes:
        lines.append(f"{comment} {note}")
    for name, value, mode in env.variables:
        if shell == "sh":
            if mode == "prepend":
                lines.append(f'export {name}={shlex.quote(value)}"${{{name}:+:${name}}}"')
            else:
                lines.append(f"export {name}={shlex.quote(value)}")
        elif shell == "cmd":
            tail = f";%{name}%" if mode == "prepend" else ""
            lines.append(f'set "{name}={_quote_cmd(value)}{tail}"')
        else:
            escaped = value.replace("'", "''")
            if mode == "prepend":
                lines.append(f"$env:{name} = '{escaped};' + $env:{name}")
            else:
                lines.append(f"$env:{name} = '{escaped}'")
    return "\n".join(lines)
