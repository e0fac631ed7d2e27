"""Foxglove's message schemas that the run log uses, as JSON schemas (``encoding =
"jsonschema"``), built field for field from Foxglove's message definitions.

``foxglove.SceneUpdate`` (entities of primitives: arrows, cubes, spheres, cylinders, lines,
triangles, texts, models; deletions) and ``foxglove.FrameTransform`` carry the same titles,
field names, types and enumerations as Foxglove's published schemas, so that Foxglove reads
the messages as its own (the 3D panel draws a ``SceneUpdate`` and places frames by
``FrameTransform``). The other schemas of ``docs/report.md`` live in
:mod:`hoseprint.report.runlog`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FRAME_TRANSFORM", "PRIMITIVES", "SCENE_UPDATE", "TIME", "quaternion_xyzw"]

TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {
    "sec": {"type": "integer"},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _obj(title: str, description: str, **props: Any) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": props}


def _num(*names: str) -> dict[str, Any]:
    return {n: {"type": "number"} for n in names}


def _vec3(description: str = "a vector in 3D space") -> dict[str, Any]:
    return _obj("foxglove.Vector3", description, **_num("x", "y", "z"))


def _quat(description: str = "an orientation in 3D space") -> dict[str, Any]:
    return _obj("foxglove.Quaternion", description, **_num("x", "y", "z", "w"))


def _color(description: str = "RGBA, each 0 … 1") -> dict[str, Any]:
    return _obj("foxglove.Color", description, **_num("r", "g", "b", "a"))


def _pose(description: str) -> dict[str, Any]:
    return _obj("foxglove.Pose", description, position=_vec3(), orientation=_quat())


def _array(items: dict[str, Any], description: str) -> dict[str, Any]:
    return {"type": "array", "items": items, "description": description}


def _enum(title: str, description: str, *names: str) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "integer",
            "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_POINT3 = _obj("foxglove.Point3", "a position in 3D space", **_num("x", "y", "z"))
_INDICES = _array({"type": "integer", "minimum": 0}, "indices into points and colors")
_COLORS = _array(_color(), "per-point colors (as many as points)")

#: An entity's primitive arrays, by field name.
PRIMITIVES: dict[str, dict[str, Any]] = {
    "arrows": _obj("foxglove.ArrowPrimitive", "an arrow", pose=_pose("the tail and direction"),
                   **_num("shaft_length", "shaft_diameter", "head_length", "head_diameter"),
                   color=_color()),
    "cubes": _obj("foxglove.CubePrimitive", "a box", pose=_pose("its centre"),
                  size=_vec3("its size"), color=_color()),
    "spheres": _obj("foxglove.SpherePrimitive", "a sphere or ellipsoid",
                    pose=_pose("its centre"), size=_vec3("its diameters"), color=_color()),
    "cylinders": _obj("foxglove.CylinderPrimitive", "a cylinder or truncated cone",
                      pose=_pose("its centre"), size=_vec3("its bounding box"),
                      **_num("bottom_scale", "top_scale"), color=_color()),
    "lines": _obj("foxglove.LinePrimitive", "points joined by lines",
                  type=_enum("foxglove.LineType", "how the points are joined",
                             "LINE_STRIP", "LINE_LOOP", "LINE_LIST"),
                  pose=_pose("the lines' origin in the frame"), thickness={"type": "number"},
                  scale_invariant={"type": "boolean"}, points=_array(_POINT3, "the points"),
                  color=_color(), colors=_COLORS, indices=_INDICES),
    "triangles": _obj("foxglove.TriangleListPrimitive", "a list of triangles",
                      pose=_pose("the triangles' origin in the frame"),
                      points=_array(_POINT3, "vertices, three a triangle"), color=_color(),
                      colors=_COLORS, indices=_INDICES),
    "texts": _obj("foxglove.TextPrimitive", "a text label", pose=_pose("the text's centre"),
                  billboard={"type": "boolean"}, font_size={"type": "number"},
                  scale_invariant={"type": "boolean"}, color=_color(), text={"type": "string"}),
    "models": _obj("foxglove.ModelPrimitive", "a 3D model file",
                   pose=_pose("the model's origin"), scale=_vec3("its scale"), color=_color(),
                   override_color={"type": "boolean"}, url={"type": "string"},
                   media_type={"type": "string"},
                   data={"type": "string", "contentEncoding": "base64"}),
}

_ENTITY = _obj(
    "foxglove.SceneEntity", "a visual element of the 3D scene, in one frame",
    timestamp=TIME, frame_id={"type": "string"}, id={"type": "string"}, lifetime=_DURATION,
    frame_locked={"type": "boolean"},
    metadata=_array(_obj("foxglove.KeyValuePair", "a key and its value",
                         key={"type": "string"}, value={"type": "string"}), "metadata"),
    **{name: _array(item, f"{name} primitives") for name, item in PRIMITIVES.items()})

_DELETION = _obj("foxglove.SceneEntityDeletion", "entities to remove", timestamp=TIME,
                 type=_enum("foxglove.SceneEntityDeletionType", "which entities",
                            "MATCHING_ID", "ALL"), id={"type": "string"})

#: ``foxglove.SceneUpdate``: entities to add or replace, entities to delete.
SCENE_UPDATE = _obj("foxglove.SceneUpdate", "an update to the entities of a 3D scene",
                    deletions=_array(_DELETION, "entities to delete"),
                    entities=_array(_ENTITY, "entities to add or replace"))

#: ``foxglove.FrameTransform``: the pose of ``child_frame_id`` in ``parent_frame_id``.
FRAME_TRANSFORM = _obj("foxglove.FrameTransform", "a transform between two frames",
                       timestamp=TIME, parent_frame_id={"type": "string"},
                       child_frame_id={"type": "string"},
                       translation=_vec3("the child's origin in the parent"),
                       rotation=_quat("the child's orientation in the parent"))


def quaternion_xyzw(rotation: Any) -> dict[str, float]:
    """A rotation matrix ``(3, 3)`` as Foxglove's quaternion ``{x, y, z, w}`` (``w >= 0``)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}
