"""The library: items by id."""

from __future__ import annotations

from assets.base import Asset


class UnknownAssetError(ValueError):
    pass


_LIBRARY: dict[str, Asset] = {}


def register(asset: Asset) -> Asset:
    if not asset.id or asset.id in _LIBRARY:
        raise ValueError(f"asset id {asset.id!r} is empty or registered twice")
    _LIBRARY[asset.id] = asset
    return asset


def get(asset_id: str) -> Asset:
    try:
        return _LIBRARY[asset_id]
    except KeyError:
        raise UnknownAssetError(
            f"unknown asset {asset_id!r} (known: {', '.join(sorted(_LIBRARY))})") from None


def all_assets() -> list[Asset]:
    return [_LIBRARY[k] for k in sorted(_LIBRARY)]
