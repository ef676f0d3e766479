"""The built-in items. Importing this package registers every item in `assets.registry`."""

from assets.items import drawer, roller, table, wall  # noqa: F401  (import registers)
