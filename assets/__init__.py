"""The asset library of therapy items: geometry (trimesh), physical parameters with units and ranges,
affordances, MuJoCo bodies, thumbnails, and import of a user's own mesh.

Importing `assets` registers every built-in item (`assets.all_assets()`, `assets.get(id)`).
Frame and naming conventions: see `assets.base`.
"""

from assets.base import CATEGORIES, Affordance, Asset, ParamError, ParamSpec
from assets.registry import UnknownAssetError, all_assets, get, register
from assets.layout import SITE_KINDS, LayoutAsset, site_name
from assets.export import export, scene
from assets.mesh_import import CustomMeshAsset, MeshImportError, MeshReport, import_mesh
from assets.thumbnails import thumbnail
import assets.items  # noqa: F401,E402  (registers the built-in items)

__all__ = ["CATEGORIES", "SITE_KINDS", "Affordance", "Asset", "CustomMeshAsset", "LayoutAsset", "MeshImportError",
           "MeshReport", "ParamError", "ParamSpec", "UnknownAssetError", "all_assets", "export", "get",
           "import_mesh", "register", "scene", "site_name", "thumbnail"]
