"""Labelled HDF5 datasets, the one way every writer makes them: an axis is a dimension scale with units, and a
dataset over axes has units, a description and its dimensions attached to those scales (netCDF readers such as
xarray's h5netcdf engine then see named dimensions with coordinates)."""

from __future__ import annotations

from typing import Any, Sequence

import h5py


def write_scale(fh: h5py.Group, name: str, values, units: str) -> h5py.Dataset:
    """Dataset `name` of `values` with `units`, made a dimension scale named after it."""
    ds = fh.create_dataset(name, data=values)
    ds.attrs["units"] = units
    ds.make_scale(name)
    return ds


def write_labelled(fh: h5py.Group, name: str, data, dims: Sequence[str | h5py.Dataset], units: str,
                   description: str | None = None, *, compress: bool = False, label: bool = False,
                   attrs: dict[str, Any] | None = None) -> h5py.Dataset:
    """Dataset `name` of `data` whose dimension i is attached to the scale `dims[i]` (a scale dataset, or the name
    of one in `fh`; fewer scales than dimensions leave the rest bare). `label` also names each dimension after its
    scale; `compress` stores it gzip + shuffle; `attrs` are added after units and description."""
    opts = {"compression": "gzip", "shuffle": True, "fletcher32": True} if compress else {}  # a flipped bit fails to read
    ds = fh.create_dataset(name, data=data, **opts)
    ds.attrs["units"] = units
    if description is not None:
        ds.attrs["description"] = description
    for k, v in (attrs or {}).items():
        ds.attrs[k] = v
    for i, scale in enumerate(dims):
        scale = fh[scale] if isinstance(scale, str) else scale
        ds.dims[i].attach_scale(scale)
        if label:
            ds.dims[i].label = scale.name.rsplit("/", 1)[-1]
    return ds
