"""The built-in items. Importing this package registers every item in `assets.registry`."""

from assets.items import (bar, crate, door, drawer, ft_sensor, handle, lift_bar, roller, shelf,  # noqa: F401
                          stance, table, treadmill, wall)
