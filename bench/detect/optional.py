"""Detectors whose library is a package of its own: importing it, or saying how to install it."""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
from types import ModuleType

from deckmark.errors import MissingToolError


def missing(detector: str, package: str, install: str) -> MissingToolError:
    """The error for a detector whose package is absent, naming how to install it."""
    return MissingToolError(f"the '{detector}' detector needs {package}, which is not installed: {install}",
                            source=package, field="detector")


def import_package(module: str, detector: str, package: str, install: str) -> ModuleType:
    """The detector's library, or :func:`missing`'s error."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise missing(detector, package, install) from None


def is_installed(module: str) -> bool:
    """Whether ``module`` can be imported (without importing it)."""
    return importlib.util.find_spec(module) is not None


def installed_version(package: str) -> str | None:
    """The installed distribution's version, or None where it is not installed."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None
