"""The 1978 card files, read and written: the public names of the card modules.

Vehicle file: TR 12413 Appendix II (:mod:`ridejax.vehicle_cards` reads it,
:mod:`ridejax.vehicle_writer` writes it).  Terrain file: Appendix III
(:mod:`ridejax.terrain_cards`).  Their fixed columns are :mod:`ridejax._columns`'.  Every
problem is an :class:`~ridejax.errors.InputError` that names the file, the card, the
columns and the field.  Writers produce files that these readers read back to the same
numbers; outputs are written atomically (temporary file in the same folder, then
renamed: :func:`atomic_write_text`).  The shipped files by name are
:mod:`ridejax.catalog`'s.
"""

from ._columns import SPACED_COLUMNS
from ._io import atomic_write_text
from .terrain_cards import (
    format_terrain,
    parse_terrain,
    read_terrain,
    write_terrain,
    write_terrain_set,
)
from .vehicle_cards import field_location, parse_vehicle, read_vehicle
from .vehicle_writer import format_vehicle, write_vehicle

__all__ = [
    "parse_vehicle",
    "read_vehicle",
    "format_vehicle",
    "write_vehicle",
    "field_location",
    "parse_terrain",
    "read_terrain",
    "format_terrain",
    "write_terrain",
    "write_terrain_set",
    "atomic_write_text",
    "SPACED_COLUMNS",
]
