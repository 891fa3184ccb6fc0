"""xacro → URDF on the caller's machine (the service never runs xacro: it evaluates the file's expressions).

    from kinserve.expand import expand_xacro
    urdf = expand_xacro("robot.urdf.xacro", mappings={"arm_id": "fr3"}, package_dirs={"my_robot": "~/ws/src/my_robot"})

Uses the ``xacro`` package from PyPI (``pip install 'kinserve[xacro]'``). That package resolves ``$(find pkg)``
(and ``find('pkg')`` in ``${…}``) through ROS 2's ``ament_index_python``, which is not on PyPI: here the package's
folder is taken from ``package_dirs`` instead, and a package not named there is an error naming it.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

_LOCK = threading.Lock()  # xacro keeps its state in module globals: one expansion at a time


class XacroError(ValueError):
    """A xacro file that could not be expanded: the reason, as xacro or the package lookup gave it."""


def expand_xacro(
    path: str | os.PathLike[str],
    mappings: Mapping[str, str] | None = None,
    package_dirs: Mapping[str, str | os.PathLike[str]] | None = None,
) -> str:
    """The URDF text that ``xacro path name:=value…`` makes, with ``mappings`` as the ``name:=value`` arguments
    and ``$(find pkg)`` resolved to ``package_dirs[pkg]`` (a folder: the package's share directory)."""
    try:
        import xacro
        from xacro import substitution_args
    except ImportError as exc:
        raise XacroError("expanding xacro needs the xacro package: pip install 'kinserve[xacro]' (or xacro)") from exc
    folders = {name: str(Path(folder).expanduser().resolve()) for name, folder in (package_dirs or {}).items()}

    def find(package: str) -> str:
        if package not in folders:
            raise XacroError(f"$(find {package}): package {package!r} is not in package_dirs (known: {sorted(folders)}); "
                             f"pass package_dirs={{{package!r}: '/path/to/{package}'}}")
        return folders[package]

    with _LOCK:
        saved = substitution_args._eval_find, substitution_args._eval_dict.get("find")
        substitution_args._eval_find = find
        substitution_args._eval_dict["find"] = find
        try:
            document: Any = xacro.process_file(str(Path(path).expanduser()), mappings=dict(mappings or {}))
        except XacroError:
            raise
        except Exception as exc:  # noqa: BLE001  (xacro raises many kinds: each is a reason to show the user)
            raise XacroError(f"xacro could not expand {os.fspath(path)!r}: {type(exc).__name__}: {exc}") from exc
        finally:
            substitution_args._eval_find, substitution_args._eval_dict["find"] = saved
    text: str = document.toxml()
    return text
