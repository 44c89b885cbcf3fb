# SPDX-License-Identifier: BSD-3-Clause
"""Where this package's shipped files are, and which file a path parameter names.

A path parameter (``robot_description_file``, ``gravity_parameters``) accepts an absolute
path, ``package://<package>/<path>``, ``~``, or a relative path: relative to the YAML file
that names it, or, for ROS parameters, to the current directory and then to this package's
``config`` directory (so ``xarm6.urdf`` is the shipped URDF).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
import sys

from .exceptions import ConfigError, InvalidValue

__all__ = ['PACKAGE', 'existing_file', 'package_root', 'resolve_file', 'shipped_urdf']

PACKAGE = 'nullspace_collision'


@cache
def package_root() -> Path:
    """Return the directory that holds this package's ``config`` (source tree or share dir).

    Looks beside the source tree (a checkout or an editable install), then in
    ``<prefix>/share/nullspace_collision``, then asks ``ament_index_python`` (colcon).

    Raises:
        ConfigError: no candidate holds ``config/xarm6.urdf``.
    """
    candidates = [Path(__file__).resolve().parent.parent,
                  Path(sys.prefix) / 'share' / PACKAGE]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    for root in candidates:
        if (root / 'config' / 'xarm6.urdf').is_file():
            return root
    tried = ', '.join(str(c) for c in candidates)
    raise ConfigError(f'{PACKAGE}: config/xarm6.urdf not found (looked in {tried})')


def shipped_urdf() -> Path:
    """Return the shipped xArm 6 URDF, ``config/xarm6.urdf``."""
    return package_root() / 'config' / 'xarm6.urdf'


def _package_share(package: str, parameter: str, value: str) -> Path:
    if package == PACKAGE:
        return package_root()
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError) as err:
        raise InvalidValue(parameter, repr(value),
                           f'a package:// URI of an installed package ({err})') from err


def resolve_file(value: str, parameter: str, base_dir: Path | None = None) -> Path:
    """Return the file a path parameter names (see the module docstring for the forms).

    Args:
        value: the parameter's value.
        parameter: its name, for messages.
        base_dir: directory of the YAML file that named it, or None for ROS parameters.

    Returns:
        An absolute path (not checked for existence).

    Raises:
        InvalidValue: a malformed ``package://`` URI or an unknown package.
    """
    if value.startswith('package://'):
        package, _, rest = value[len('package://'):].partition('/')
        if not package or not rest:
            raise InvalidValue(parameter, repr(value), 'package://<package>/<path>')
        return _package_share(package, parameter, value) / rest
    path = Path(value).expanduser()
    if path.is_absolute():
        return path
    if base_dir is not None:
        return (base_dir / path).resolve()
    here = Path.cwd() / path
    if here.exists():
        return here.resolve()
    shipped = package_root() / 'config' / path
    return shipped if shipped.exists() else here.resolve()


def existing_file(value: str, parameter: str, base_dir: Path | None) -> str:
    """Return the absolute path of the file ``value`` names, which must exist.

    Raises:
        ConfigError: the file does not exist or is not a file (names the parameter).
        InvalidValue: a malformed ``package://`` URI.
    """
    path = resolve_file(value, parameter, base_dir)
    if not path.is_file():
        reason = 'is not a file' if path.exists() else 'does not exist'
        raise ConfigError(f'{parameter}: {value!r} {reason} (resolved to {str(path)!r})')
    return str(path)
