"""The 3-D scene of the editor: the room, the robot at its base pose with its tool, the patient's
stance, and one clickable node per task object, kept in step with the task document.

Objects are drawn from `asset.meshes(params)`, parts of one colour merged into one mesh (fewer
scene nodes), cached by (asset, parameters) so 200 copies of an item cost one mesh build. Updates
are incremental: a move sends one pose, a parameter change re-sends one object's meshes, and each
batch goes out in one `server.atomic()` block.
"""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Callable

import numpy as np
import trimesh

import assets

from studio.editor.spec_view import spec_of

SELECTED_RGB = (255, 150, 30)
PROBLEM_RGB = (230, 40, 40)
FLOOR_RGB = (214, 214, 208)
WALL_RGB = (236, 234, 228)
STANCE_RGB = (60, 130, 220)
ROOM_HALF_M = 2.5
# The standing patient drawn at the stance and seen by the collision check: a capsule (stance frame, m).
PATIENT_RADIUS_M = 0.16
PATIENT_HALF_LENGTH_M = 0.6  # half the cylinder between the two half-spheres
PATIENT_CENTRE_Z_M = 0.81


@lru_cache(maxsize=512)
def _object_meshes(asset_id: str, params_json: str) -> tuple[tuple[tuple[int, int, int], np.ndarray, np.ndarray], ...]:
    """(rgb, vertices, faces) per colour of the item built with `params_json` (a JSON dict)."""
    item = assets.get(asset_id)
    parts = item.meshes(item.resolve(json.loads(params_json)))
    by_colour: dict[tuple[int, int, int], list[trimesh.Trimesh]] = {}
    for mesh in parts.values():
        rgb = tuple(int(c) for c in np.asarray(mesh.visual.main_color)[:3])
        by_colour.setdefault(rgb, []).append(mesh)
    result = []
    for rgb, meshes in sorted(by_colour.items()):
        merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        result.append((rgb, np.asarray(merged.vertices, np.float32), np.asarray(merged.faces, np.uint32)))
    return tuple(result)


def _tint(rgb, target, amount: float) -> tuple[int, int, int]:
    return tuple(int(round((1 - amount) * c + amount * t)) for c, t in zip(rgb, target))


class ObjectNode:
    """One task object in the scene: a frame at its pose holding one mesh per colour."""

    def __init__(self, scene, object_id: str, asset_id: str, params: dict, pose: dict,
                 on_click: Callable[[str, object], None]):
        self.scene, self.object_id = scene, object_id
        self.key = (asset_id, json.dumps(params, sort_keys=True))
        self.frame = scene.add_frame(f"/objects/{object_id}", show_axes=False,
                                     position=tuple(pose["pos"]), wxyz=tuple(pose["quat"]))
        self.frame.on_click(lambda event: on_click(object_id, event))
        self.meshes = []
        self.base_colours = []
        for i, (rgb, vertices, faces) in enumerate(_object_meshes(*self.key)):
            self.meshes.append(scene.add_mesh_simple(f"/objects/{object_id}/part{i}", vertices, faces, color=rgb))
            self.base_colours.append(rgb)
        self.state = "normal"
        self.outline = None

    def same_geometry(self, key: tuple[str, str]) -> bool:
        """True if the item built with `key` = (asset, params JSON) looks exactly like this node
        (e.g. only a mass or a friction changed): then nothing needs re-sending."""
        if key[0] != self.key[0]:
            return False
        ours, theirs = _object_meshes(*self.key), _object_meshes(*key)
        return len(ours) == len(theirs) and all(
            a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2]) for a, b in zip(ours, theirs))

    def set_pose(self, pose: dict) -> None:
        self.frame.position = tuple(pose["pos"])
        self.frame.wxyz = tuple(pose["quat"])

    def set_state(self, state: str) -> None:
        """'normal', 'selected' or 'problem' (collides / unreachable): the colour says which."""
        if state == self.state:
            return
        self.state = state
        if state == "selected" and self.outline is None:
            self.outline = self._add_outline()
        elif state != "selected" and self.outline is not None:
            self.outline.remove()
            self.outline = None
        for mesh, rgb in zip(self.meshes, self.base_colours):
            if state == "selected":
                mesh.color = _tint(rgb, SELECTED_RGB, 0.6)
            elif state == "problem":
                mesh.color = _tint(rgb, PROBLEM_RGB, 0.6)
            else:
                mesh.color = rgb

    def _add_outline(self):
        """A wireframe box around the item: the selection stays visible against any colour."""
        vertices = np.concatenate([v for _, v, _ in _object_meshes(*self.key)])
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        margin = 0.01
        return self.scene.add_box(f"/objects/{self.object_id}/outline", color=SELECTED_RGB,
                                  dimensions=tuple(float(d) for d in hi - lo + 2 * margin),
                                  position=tuple(float(c) for c in (lo + hi) / 2), wireframe=True,
                                  cast_shadow=False, receive_shadow=False)

    def remove(self) -> None:
        self.frame.remove()


def add_room(scene) -> None:
    """Floor, two walls and a 10 cm grid: a sense of scale around the robot (z up, m)."""
    scene.set_up_direction("+z")
    scene.add_box("/room/floor", color=FLOOR_RGB, dimensions=(2 * ROOM_HALF_M, 2 * ROOM_HALF_M, 0.01),
                  position=(0.0, 0.0, -0.006), cast_shadow=False)
    scene.add_box("/room/wall_back", color=WALL_RGB, dimensions=(0.02, 2 * ROOM_HALF_M, 2.4),
                  position=(ROOM_HALF_M, 0.0, 1.2), cast_shadow=False)
    scene.add_box("/room/wall_side", color=WALL_RGB, dimensions=(2 * ROOM_HALF_M, 0.02, 2.4),
                  position=(0.0, ROOM_HALF_M, 1.2), cast_shadow=False)
    scene.add_grid("/room/grid", width=2 * ROOM_HALF_M, height=2 * ROOM_HALF_M, cell_size=0.1,
                   section_size=0.5, position=(0.0, 0.0, 0.001))


def add_stance(scene, pose):
    """The patient's stance (a `tasks.model.Pose`): two footprints and a translucent standing
    figure, facing the stance's x."""
    frame = scene.add_frame("/patient", show_axes=False, position=tuple(pose.pos), wxyz=tuple(pose.quat))
    for side, y in (("left", 0.11), ("right", -0.11)):
        scene.add_box(f"/patient/foot_{side}", color=STANCE_RGB, dimensions=(0.26, 0.1, 0.01),
                      position=(0.03, y, 0.005))
    body = trimesh.creation.capsule(height=2 * PATIENT_HALF_LENGTH_M, radius=PATIENT_RADIUS_M, count=[16, 16])
    scene.add_mesh_simple("/patient/figure", body.vertices, body.faces, color=STANCE_RGB, opacity=0.18,
                          position=(0.0, 0.0, PATIENT_CENTRE_Z_M), cast_shadow=False)
    scene.add_label("/patient/label", "patient", position=(0.0, 0.0, 1.95))
    return frame


class RobotView:
    """The arm at its base pose (all joints zero) with the task's tool on the flange, drawn from the
    MuJoCo spec the task compiler builds for the robot (`tasks.compile.robot_spec`: arm, pedestal,
    tool), so the editor cannot show a different robot from the one that is simulated."""

    def __init__(self, scene):
        self.scene = scene
        self.view = None
        self.model = None  # the MjModel drawn
        self.key = None

    def show(self, robot) -> None:
        """Draw the task's `robot` section (a `tasks.model.Robot`) unless it is the one shown."""
        key = json.dumps([robot.base.to_json(), robot.tool.to_json()], sort_keys=True)
        if key == self.key:
            return
        import mujoco

        from tasks.compile import robot_spec

        from studio.editor.mjgeom import ModelView

        try:
            spec = robot_spec(robot)
        except ValueError:
            # an unknown or invalid tool is a validation error shown elsewhere; draw the bare arm
            spec = robot_spec(robot, with_tool=False)
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        if self.view is not None:
            self.view.remove()
        self.view = ModelView(self.scene, "/robot", model)
        self.view.update(data)
        self.model, self.key = model, key


def _json_key(params: dict) -> str:
    return json.dumps(params, sort_keys=True)


class EditScene:
    """The 3-D view of the task under edit: room, robot, stance, one node per object (tinted for the
    selection and for problems the checks found) and the move gizmo on the selection. Objects are
    moved in the document on the gizmo's release (live feedback only while dragging)."""

    def __init__(self, server, session, guarded):
        self.server, self.session, self._guarded = server, session, guarded
        self.scene = server.scene
        self.nodes: dict[str, ObjectNode] = {}
        self.problem_ids: set[str] = set()
        self.dragging = False
        # Shadows cost several render passes; software WebGL (no GPU) becomes sluggish with them. So
        # does viser's default image-based lighting (an HDRI environment map): an idle drawer scene
        # cost Chromium's software GL 46-54 s of CPU in 30 s with it, 16-20 s with a hemisphere light
        # giving the shaded sides their ambient instead (and looks nearly the same).
        self.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.scene.configure_environment_map(hdri=None)
        self.scene.add_light_hemisphere("/ambient_light", sky_color=(255, 255, 255), ground_color=(120, 110, 100),
                                        intensity=1.5)
        add_room(self.scene)
        server.initial_camera.position = (-1.4, -2.4, 2.0)
        server.initial_camera.look_at = (0.5, 0.0, 0.6)
        self.robot = RobotView(self.scene)
        self.stance = add_stance(self.scene, spec_of(session.task).patient.stance)
        self.gizmo = self.scene.add_transform_controls("/gizmo", scale=0.45, visible=False, depth_test=False)
        self.gizmo.on_update(self._on_gizmo)

    # -- following the document ------------------------------------------------------------------

    def sync_objects(self, object_ids=None) -> None:
        """Bring the object nodes in line with the document (all of them, or `object_ids`)."""
        task = self.session.task
        present = {obj["id"]: obj for obj in task.objects}
        wanted = set(present) | set(self.nodes) if object_ids is None else set(object_ids)
        for object_id in sorted(wanted):
            obj = present.get(object_id)
            node = self.nodes.get(object_id)
            if obj is None:
                if node is not None:
                    node.remove()
                    del self.nodes[object_id]
                continue
            params = task.object_params(object_id)
            key = (obj["asset"], _json_key(params))
            if node is not None and node.key != key:
                if node.same_geometry(key):
                    node.key = key
                else:
                    node.remove()
                    node = None
            if node is None:
                self.nodes[object_id] = ObjectNode(self.scene, object_id, obj["asset"], params, obj["pose"],
                                                   self._on_click)
            else:
                node.set_pose(obj["pose"])
        self.colour()

    def sync_robot(self) -> None:
        self.robot.show(spec_of(self.session.task).robot)

    def sync_stance(self) -> None:
        pose = spec_of(self.session.task).patient.stance
        self.stance.position, self.stance.wxyz = tuple(pose.pos), tuple(pose.quat)

    def colour(self) -> None:
        for object_id, node in self.nodes.items():
            if object_id == self.session.selection:
                node.set_state("selected")
            elif object_id in self.problem_ids:
                node.set_state("problem")
            else:
                node.set_state("normal")

    def place_gizmo(self) -> None:
        object_id = self.session.selection
        if object_id is None or object_id not in self.session.task.object_ids():
            self.gizmo.visible = False
            return
        if not self.dragging:
            pose = self.session.task.object(object_id)["pose"]
            self.gizmo.position = tuple(pose["pos"])
            self.gizmo.wxyz = tuple(pose["quat"])
        self.gizmo.visible = True

    def set_visible(self, visible: bool) -> None:
        """Hide the edit scene (while a preview shows its own bodies) or show it again."""
        for node in self.nodes.values():
            node.frame.visible = visible
        if self.robot.view is not None:
            self.robot.view.set_visible(visible)
        self.gizmo.visible = visible and self.session.selection is not None

    # -- pointer ---------------------------------------------------------------------------------

    def _on_click(self, object_id: str, event) -> None:
        with self.session.lock:
            if object_id in self.session.task.object_ids():
                self.session.select(object_id)

    def _on_gizmo(self, event) -> None:
        object_id = self.session.selection
        if object_id is None or object_id not in self.nodes:
            return
        pose = {"pos": list(self.gizmo.position), "quat": list(self.gizmo.wxyz)}
        if event.phase == "start":
            self.dragging = True
        elif event.phase == "update":
            self.nodes[object_id].set_pose(pose)  # live feedback only; the document moves on release
        else:
            self.dragging = False
            self._guarded(event.client, lambda: self.session.move(object_id, pose["pos"], pose["quat"], snap=True))
            with self.session.lock:
                self.place_gizmo()
