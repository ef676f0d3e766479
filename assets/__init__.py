"""The asset library of therapy items: geometry (trimesh), physical parameters with units and ranges,
affordances, MuJoCo bodies, thumbnails, and import of a user's own mesh."""

from assets.base import CATEGORIES, Affordance, Asset, ParamError, ParamSpec
from assets.registry import UnknownAssetError, all_assets, get, register

__all__ = ["CATEGORIES", "Affordance", "Asset", "ParamError", "ParamSpec", "UnknownAssetError",
           "all_assets", "get", "register"]
