"""The report objects every metaii call returns, and the helpers that build requests."""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, Mapping, Optional

from . import _native

#: Marks a keyword the caller left out: the request's default (the CLI's) applies. ``None`` is a value.
_UNSET: Any = type("Unset", (), {"__repr__": lambda self: "<default>"})()


def quantity(name: str, value: Any, dim: str = "length") -> Optional[float]:
    """A quantity in SI units from a float (SI: metres, radians, seconds) or the CLI's unit text ("547nm").

    Raises ``ValueError`` naming ``name`` for anything else, or for a non-finite number.
    """
    if value is None or value is _UNSET:
        return value
    if isinstance(value, str):
        return _native.quantity(name, value, dim)
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a {dim} (a number in SI units or text such as '547nm'), got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected a {dim} (a number in SI units or text such as '547nm'), got {value!r}"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite {dim}, got {v}")
    return v


def quantities(name: str, values: Any, dim: str = "length") -> Any:
    """A list of quantities (a sequence, a numpy vector, or one comma-separated string such as "460nm,547nm")."""
    if values is _UNSET:
        return values
    if isinstance(values, str):
        values = [v for v in values.split(",") if v.strip()]
    try:
        items = list(values)
    except TypeError:
        raise ValueError(f"{name}: expected a sequence of {dim}s, got {values!r}") from None
    return [quantity(f"{name}[{i}]", v, dim) for i, v in enumerate(items)]


def integer(name: str, value: Any) -> Any:
    """An integer argument (numpy integers too); refuses floats with a fraction, bools and text."""
    if value is _UNSET:
        return value
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    v = value.__index__()
    if v < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {v}")
    return v


def number(name: str, v: Any) -> Any:
    """A dimensionless number (an index, a relative spread); refuses text, bools and non-finite values."""
    if v is _UNSET:
        return v
    if isinstance(v, (bool, str)):
        raise ValueError(f"{name}: expected a number, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name}: expected a finite number, got {f}")
    return f


def index(name: str, v: Any) -> Any:
    """A refractive index: a number, or a material (a shipped material's name, or a refractiveindex.info YAML
    file as a str or path)."""
    if v is _UNSET:
        return v
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, str):
        if not v.strip():
            raise ValueError(f"{name}: expected a number, a material name or a .yml file, got {v!r}")
        return v
    return number(name, v)


def choice(name: str, value: Any, allowed: tuple) -> Any:
    """One of ``allowed`` (strings)."""
    if value is _UNSET:
        return value
    if value not in allowed:
        raise ValueError(f"{name}: expected one of {', '.join(allowed)}, got {value!r}")
    return value


def system_spec(system: Any) -> Any:
    """A system argument as the request's ``system`` field: a :class:`System`, a built-in name or a path."""
    if system is None or system is _UNSET:
        return _UNSET
    spec = getattr(system, "spec", None)
    if spec is not None:
        return spec
    if isinstance(system, (str, os.PathLike)):
        return os.fspath(system)
    raise ValueError(f"system: expected a metaii.System, a built-in name or a path, got {system!r}")


def path_arg(name: str, value: Any) -> Any:
    if value is None or value is _UNSET:
        return value
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    raise ValueError(f"{name}: expected a path, got {value!r}")


def request(**fields: Any) -> Dict[str, Any]:
    """The request (a dict that Rust reads with serde): the fields given, ``_UNSET`` ones left to the
    request's default."""
    return {k: v for k, v in fields.items() if v is not _UNSET}


class Report:
    """What a metaii call returns.

    ``to_dict()`` is the JSON the command-line program prints with ``--json`` (SI units; the unit is the key's
    suffix: ``_m`` metres, ``_rad`` radians, ``_s`` seconds, ``_per_m`` per metre), and every key of it is also
    an attribute. Arrays are attributes too (numpy, handed over from Rust without a copy); they are not in
    ``to_dict()``. ``to_xarray()`` gives the arrays with named coordinates and units when xarray is installed.
    """

    _kind = "report"

    def __init__(self, json_text: str, arrays: Optional[Mapping[str, Any]] = None) -> None:
        self._json = json_text
        self._dict: Optional[Dict[str, Any]] = None
        self._arrays: Dict[str, Any] = dict(arrays or {})

    def _data(self) -> Dict[str, Any]:
        if self._dict is None:
            self._dict = json.loads(self._json)
        return self._dict

    def to_dict(self) -> Dict[str, Any]:
        """The report as the CLI's ``--json`` prints it (a fresh copy)."""
        return json.loads(self._json)

    def to_json(self) -> str:
        """The report's JSON text, exactly as the CLI prints it."""
        return self._json

    @property
    def arrays(self) -> Dict[str, Any]:
        """The report's arrays by name."""
        return dict(self._arrays)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        arrays = self.__dict__.get("_arrays", {})
        if name in arrays:
            return arrays[name]
        d = self._data()
        if name in d:
            return d[name]
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r} (keys: {', '.join(sorted(d))})")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self._data()) | set(self._arrays))

    def __repr__(self) -> str:
        d = self._data()
        shown = [f"{k}={d[k]!r}" for k in list(d)[:4] if not isinstance(d[k], (dict, list))]
        arrays = ", ".join(f"{k}{tuple(getattr(v, 'shape', ()))}" for k, v in self._arrays.items() if hasattr(v, "shape"))
        return f"<{type(self).__name__} {' '.join(shown)}{' arrays: ' + arrays if arrays else ''}>"

    def to_xarray(self):
        """The arrays as an ``xarray.Dataset`` with named coordinates and units (``attrs['units']``)."""
        raise NotImplementedError(f"{type(self).__name__} has no to_xarray(); its arrays: {', '.join(self._arrays) or 'none'}")


def xarray():
    """The xarray module, or an ImportError saying how to get it."""
    try:
        import xarray as xr
    except ImportError:
        raise ImportError("to_xarray() needs xarray: pip install xarray (numpy is metaii's only requirement)") from None
    return xr


def da(xr, data, dims, coords, units, name=None):
    """A DataArray with units on it and on each coordinate."""
    arr = xr.DataArray(data, dims=dims, coords={k: (k, v[0], {"units": v[1]}) for k, v in coords.items()}, name=name)
    arr.attrs["units"] = units
    return arr
