"""Contact rendering at 1 kHz: virtual surfaces felt through a proxy (god-object), the paint roller,
and the small virtual dynamics of task objects (drawer, door, bar).

Everything is in the robot's base frame, SI units. The tool is a sphere of radius `radius_m` at
`offset_m` in the flange frame. A renderer's `render(flange_pos, flange_quat, flange_twist)` returns
the wrench (force N, torque N m about the flange origin, base axes) that the virtual world exerts
on the tool; a session adds it to the measured hand wrench before the admittance.

Proxy model (Zilles & Salisbury's god-object, Ruspini's proxy): while the tool is inside a surface,
a proxy point stays on the surface (offset by the tool radius); the rendered force is the spring
K (proxy - tool) plus a normal damper. Coulomb friction: the proxy sticks while the tangential
spring force is inside the friction cone (|F_t| <= mu_s F_n) and otherwise slides to the cone's
edge (|F_t| = mu_k F_n). Every element's stiffness and damping is checked against Colgate's bound
with the damping of the device it is coupled to (see `haptics.passivity`).

Modules: `geometry` (checks, 3-vector math), `shapes` (the surfaces), `from_model` (surfaces from
a MuJoCo model), `proxy` (materials, the tool, proxy contact), `objects` (1-DOF drawer, door,
bar), `renderer` (the sum, wrench out), `_kernels` (their per-tick math compiled with numba, on
float64 arrays bound at construction; imported when the first object is built, not with the package).
"""
from .from_model import surfaces_from_model
from .geometry import cross
from .objects import Coupling, HingeObject, OneDof, OneDofParams, PrismaticObject
from .proxy import ContactMaterial, SurfaceContact, Tool, ToolState
from .renderer import ContactElement, ContactRenderer
from .shapes import Box, Capsule, Cylinder, MeshSurface, Plane, Sphere, Surface

__all__ = ["surfaces_from_model", "cross", "Coupling", "HingeObject", "OneDof", "OneDofParams", "PrismaticObject",
           "ContactMaterial", "SurfaceContact", "Tool", "ToolState", "ContactElement", "ContactRenderer", "Box",
           "Capsule", "Cylinder", "MeshSurface", "Plane", "Sphere", "Surface"]
