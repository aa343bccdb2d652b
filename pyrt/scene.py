"""Loading darts JSON scenes into plain Python objects (every error names its JSON path).

Top level: ``camera``, ``sampler``, ``background``, ``accelerator``, ``integrator``,
``media`` (pyrt/media.py), ``materials``, ``surfaces``.

- ``camera``: ``medium`` (the medium around the camera and outside every closed surface),
  ``transform``, ``vertical fov`` (degrees, default 90), ``resolution`` (default
  [512, 512]), ``focus distance`` (default 1), ``aperture diameter`` (default 0 = pinhole),
  Blender's ``aperture blades``, ``aperture rotation`` (degrees), ``aperture ratio``.
- ``sampler``: ``{"type": "independent", "samples": N}`` (default 1 sample).
- ``integrator``: ``type`` ``path tracer mats|nee|mis`` (default mis), ``max bounces``
  (default 64), ``russian roulette`` (default true), pyrt's ``mis heuristic``
  (``power`` or ``balance``); ``volpath`` (alias ``volume path tracer mis``, the exporter's
  name), the volumetric path tracer with NEE and MIS, which scenes with media or transparent
  surfaces always use (kernels/volpath.cl).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import layout
from .adaptive import DEFAULT_MIN_SAMPLES, DEFAULT_THRESHOLD, ESTIMATORS, AdaptiveSettings
from .envmap import Envmap
from .errors import SceneError
from .geometry import Mesh, Shape, load_mesh, make_planar, make_sphere, make_triangle
from .jsonpath import MAX_NUMBER, Node, check_tree, parse_json
from .lights import LIGHT_TYPES, PunctualLight, parse_light
from .materials import Material, MaterialTable
from .media import Medium, parse_medium
from .textures import IMAGE_KEYS, MAPPING_TYPES, TEXTURE_TYPES, TextureTable, texture_matrix
from .transform import parse_transform

TOP_LEVEL_KEYS = {
    "camera",
    "sampler",
    "background",
    "accelerator",
    "integrator",
    "media",
    "materials",
    "surfaces",
}
# darts' default background radiance (its Scene's m_background), for scenes that give none.
DEFAULT_BACKGROUND = 0.2

INTEGRATORS = {
    "path tracer mats": "mats",
    "path tracer nee": "nee",
    "path tracer mis": "mis",
    "volpath": "volpath",
    "volume path tracer mis": "volpath",
    "volume path tracer": "volpath",
    "path tracer mixture": "mixture",
    "ao": "ao",
    "normals": "normals",
}


@dataclass
class Camera:
    to_world: np.ndarray
    vertical_fov: float = 90.0
    width: int = 512
    height: int = 512
    focus_distance: float = 1.0
    aperture_radius: float = 0.0
    aperture_blades: int = 0
    aperture_rotation: float = 0.0
    aperture_ratio: float = 1.0
    medium: int = -1  # index into Scene.media; -1: vacuum
    medium_node: Node | None = None  # the 'medium' value, while it is resolved

    def record(self) -> np.ndarray:
        m = self.to_world
        r = np.zeros(1, dtype=layout.CAMERA)
        axes = [m[:3, i] / np.linalg.norm(m[:3, i]) for i in range(3)]
        r["origin"] = m[:3, 3]
        r["right"], r["up"], r["forward"] = axes[0], axes[1], -axes[2]
        r["tan_half_fov"] = math.tan(math.radians(self.vertical_fov) / 2.0)
        r["aspect"] = self.width / self.height
        r["width"], r["height"] = self.width, self.height
        r["lens_radius"] = self.aperture_radius
        r["focus_distance"] = self.focus_distance
        r["aperture_blades"] = self.aperture_blades
        r["aperture_rotation"] = math.radians(self.aperture_rotation)
        r["aperture_ratio"] = self.aperture_ratio
        r["medium"] = self.medium
        return r


@dataclass
class Integrator:
    kind: str = "mis"  # "mats", "nee", "mis", "mixture", "volpath", "ao" or "normals"
    max_bounces: int = 64
    russian_roulette: bool = True
    mis_power: float = 2.0  # the power heuristic's exponent; 1 is the balance heuristic


@dataclass
class Scene:
    file: str
    camera: Camera
    integrator: Integrator = field(default_factory=Integrator)
    samples: int = 1
    background: np.ndarray = field(default_factory=lambda: np.full(3, DEFAULT_BACKGROUND))
    materials: list[Material] = field(default_factory=list)
    shapes: list[Shape] = field(default_factory=list)
    meshes: list[Mesh] = field(default_factory=list)
    lights: list[PunctualLight] = field(default_factory=list)
    media: list[Medium] = field(default_factory=list)
    media_named: dict[str, int] = field(default_factory=dict)
    adaptive: AdaptiveSettings | None = None  # the scene's adaptive sampler, if it has one
    material_table: MaterialTable | None = None  # while the scene is parsed
    textures: TextureTable = field(default_factory=TextureTable)  # pyrt/textures.py
    background_texture: int = -1  # the root node of a textured background, else -1
    envmap: Envmap | None = None  # an environment map background (pyrt/envmap.py), a light

    @property
    def uses_media(self) -> bool:
        """Some material or the camera refers to a medium."""
        return self.camera.medium >= 0 or any(m.interior_medium >= 0 for m in self.materials)

    @property
    def needs_volpath(self) -> bool:
        """Media or null (transparent) boundaries: only kernels/volpath.cl renders them."""
        return self.uses_media or any(m.type == layout.MAT_TRANSPARENT for m in self.materials)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a darts JSON scene; raises SceneError (one line) on bad input."""
    path = Path(path)
    file = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(file, "", f"cannot read the scene: {exc.strerror or exc}") from None
    return parse_scene(parse_json(data, file), path.parent)


def parse_scene(root: Node, scene_dir: Path) -> Scene:
    """Validate a parsed scene. Overflow in the arithmetic (a scale of 1e300) gives inf, which
    the checks report with a JSON path; numpy's warnings about it would only add lines."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _parse_scene(root, scene_dir)


def _parse_scene(root: Node, scene_dir: Path) -> Scene:
    check_tree(root)
    if root.is_dict() and root.has("tests") and root.has("type") and not root.has("camera"):
        root.fail(
            "this is an input of darts' unit-test harness (top-level 'type' and 'tests'), "
            "not a scene"
        )
    root.check_keys(TOP_LEVEL_KEYS)
    camera = parse_camera(root.child("camera"))
    scene = Scene(root.file, camera, textures=TextureTable(scene_dir))
    media_named: dict[str, int] = {}
    if root.has("media"):
        media = root.child("media")
        if not media.is_list():
            media.fail("'media' must be a list of media")
        for item in media.items():
            medium = parse_medium(item)
            if not medium.name:
                item.fail("a medium in the 'media' list needs a 'name'")
            if medium.name in media_named:
                item.child("name").fail(f"duplicate medium name '{medium.name}'")
            media_named[medium.name] = len(scene.media)
            scene.media.append(medium)
    scene.media_named = media_named
    if camera.medium_node is not None:
        camera.medium = _medium_index(camera.medium_node, scene)
    if root.has("sampler"):
        parse_sampler(root.child("sampler"), scene)
    if root.has("background"):
        background = root.child("background")
        scene.envmap = parse_envmap(background, scene.textures)
        if scene.envmap is not None:
            scene.background = np.zeros(3)  # the envmap light carries all of it
        else:
            scene.background, scene.background_texture = parse_background(
                background, scene.textures
            )
    if root.has("accelerator"):
        accelerator = root.child("accelerator")
        accelerator.check_keys({"type", "max prims in node", "max leaf size", "split method"})
        accelerator.string("type", "")  # any name: pyrt builds its own BVH
    if root.has("integrator"):
        scene.integrator = parse_integrator(root.child("integrator"))

    table = MaterialTable(lambda material: _resolve_interior(material, scene), scene.textures)
    table.materials = scene.materials
    scene.material_table = table
    if root.has("materials"):
        table.declare(root.child("materials"))
    named = table.named

    for item in root.child("surfaces").items() if root.has("surfaces") else []:
        parse_surface(item, scene, named, scene_dir)
    scene.material_table = None
    if scene.needs_volpath and scene.integrator.kind != "volpath":
        scene.integrator.kind = "volpath"  # the surface path tracers cannot render media
    return scene


ADAPTIVE_KEYS = {"min samples", "max samples", "threshold", "estimator"}


def parse_sampler(sampler: Node, scene: Scene) -> None:
    """``independent`` (``samples``) or ``adaptive`` (pyrt/adaptive.py: ``min samples``,
    ``max samples`` or ``samples``, ``threshold``, pyrt's ``estimator``)."""
    sampler_type = sampler.string("type", "independent")
    if sampler_type not in ("independent", "adaptive"):
        sampler.child("type").fail(
            f"unknown sampler type '{sampler_type}' (supported: independent, adaptive)"
        )
    adaptive = sampler_type == "adaptive"
    sampler.check_keys({"type", "samples"} | (ADAPTIVE_KEYS if adaptive else set()))
    # sample indices are uint32 on the device
    scene.samples = sampler.integer("samples", 1, lo=1, hi=MAX_SAMPLES)
    if not adaptive:
        return
    if sampler.has("samples") and sampler.has("max samples"):
        if sampler.integer("max samples", lo=1, hi=MAX_SAMPLES) != scene.samples:
            sampler.child("max samples").fail(
                "'samples' and 'max samples' differ (an adaptive sampler reads 'samples' as its "
                "max samples: give one of them)"
            )
    default_max = scene.samples if sampler.has("samples") else 1024
    maximum = sampler.integer("max samples", default_max, lo=1, hi=MAX_SAMPLES)
    minimum = sampler.integer("min samples", min(DEFAULT_MIN_SAMPLES, maximum), lo=1, hi=maximum)
    threshold = sampler.number("threshold", DEFAULT_THRESHOLD)
    if not threshold > 0:
        sampler.child("threshold").fail(f"threshold must be > 0, got {threshold:g}")
    estimator = sampler.string("estimator", "pyrt")
    if estimator not in ESTIMATORS:
        sampler.child("estimator").fail(
            f"unknown estimator '{estimator}' (choose from {', '.join(ESTIMATORS)})"
        )
    scene.samples = maximum
    scene.adaptive = AdaptiveSettings(minimum, maximum, threshold, estimator)


ENVMAP_KEYS = {"type", "filename", "output", "interpolation", "raw", "strength", "vector"}


def parse_envmap(node: Node, textures: TextureTable) -> Envmap | None:
    """The background as an environment map (pyrt/envmap.py), else None: an ``envmap`` (the
    exporter's Environment Texture), or an ``image`` without ``vector`` or ``mapping``, as
    the background or as the ``color`` of ``{"type": "background"}``."""
    if not node.is_dict():
        return None
    strength_node = None
    if node.string("type") == "background" and node.has("color"):
        node.check_keys({"type", "color", "strength"})
        if node.has("strength"):
            strength_node = node
        node = node.child("color")
        if not node.is_dict():
            return None
    kind = node.string("type")
    if kind == "image":
        if node.has("vector") or node.has("mapping"):
            return None  # a texture evaluated with the direction as its position
        node.check_keys(IMAGE_KEYS | {"strength"})
    elif kind != "envmap":
        return None
    else:
        node.check_keys(ENVMAP_KEYS)
    vector = node.get("vector")
    rotation = envmap_rotation(vector) if vector is not None and vector.is_dict() else np.eye(3)
    output = node.string("output", "color").lower()
    if output != "color":
        node.child("output").fail(f"an envmap's output must be 'color' (got '{output}')")
    interpolation = node.string("interpolation", "linear").lower()
    if interpolation not in ("linear", "closest", "cubic", "smart"):
        node.child("interpolation").fail(
            f"unknown interpolation '{interpolation}' (supported: linear, closest, cubic, smart)"
        )
    strength = np.ones(3)
    for where in (node, strength_node):
        if where is not None and where.has("strength"):
            value = where.color("strength", 1.0)
            if np.any(value < 0):
                where.child("strength").fail("strength must be >= 0")
            strength = strength * value
    image = textures.envmap_image(node.child("filename"), node.boolean("raw", False))
    return Envmap(image, strength, linear=interpolation != "closest", rotation=rotation)


def envmap_rotation(node: Node) -> np.ndarray:
    """The rotation R that an envmap's ``vector`` applies to the direction before the lookup
    (map direction = R d): Blender's Mapping node as the exporter writes it (``{"type":
    "mapping", "transform": 4x4, "vector type": t, "vector": coord}``, any depth), or a bare
    ``coord`` (generated, object or world: in the world shader all are the direction). Only
    rotations (times a uniform scale, which the normalization removes, and reflections) keep
    the sampling exact; a location (which would make the lookup depend on more than the
    direction) or a shear is a one-line error."""
    kind = node.string("type")
    if kind == "coord":
        node.check_keys({"type", "coordinate"})
        coordinate = node.string("coordinate", "generated").lower()
        if coordinate not in ("generated", "object", "world"):
            node.child("coordinate").fail(
                f"an envmap's coordinates must be generated, object or world (got '{coordinate}')"
            )
        return np.eye(3)
    if kind != "mapping":
        node.child("type").fail(
            f"an envmap's vector must be a mapping or coord node (got '{kind}')"
        )
    node.check_keys({"type", "transform", "vector type", "vector"})
    m = texture_matrix(node.child("transform"))
    vector_type = node.string("vector type", "point").lower()
    if vector_type not in MAPPING_TYPES:
        node.child("vector type").fail(
            f"unknown vector type '{vector_type}' (supported: {', '.join(MAPPING_TYPES)})"
        )
    if vector_type == "texture":
        m = np.linalg.inv(m)
    if vector_type in ("point", "texture") and np.any(np.abs(m[:3, 3]) > 1e-9):
        node.child("transform").fail(
            "a mapping with a location on an envmap is not supported (its lookup would depend "
            "on more than the direction)"
        )
    a = m[:3, :3]
    if vector_type == "normal":
        a = np.linalg.inv(a).T
    scale = abs(np.linalg.det(a)) ** (1.0 / 3.0)
    a = a / scale
    if not np.allclose(a.T @ a, np.eye(3), atol=1e-6):
        node.child("transform").fail(
            "an envmap's mapping must be a rotation (times a uniform scale); non-uniform scale "
            "and shear are not supported"
        )
    inner = node.get("vector")
    inner_rotation = envmap_rotation(inner) if inner is not None and inner.is_dict() else np.eye(3)
    return a @ inner_rotation


def parse_background(node: Node, textures: TextureTable) -> tuple[np.ndarray, int]:
    """A color, a texture (pyrt/textures.py), or the Blender exporter's world, ``{"type":
    "background", "color": c}`` whose color may be a texture: (the color, -1) or (a
    placeholder, the texture's root node)."""
    if node.is_dict():
        kind = node.string("type")
        if kind in TEXTURE_TYPES:
            color, texture = textures.color_of(node)
            if np.any(color < 0):
                node.fail("background must be >= 0")
            return color, texture
        if kind != "background":
            node.child("type").fail(
                f"'{kind}' backgrounds are not supported yet (supported: background, "
                f"{', '.join(TEXTURE_TYPES)})"
            )
        node.check_keys({"type", "color"})
        color, texture = textures.color(node, "color", 0.0)
        where = node.child("color")
    else:
        color, texture, where = node.as_vector(3), -1, node
    if np.any(color < 0):
        where.fail("background must be >= 0")
    return color, texture


def _medium_index(node: Node, scene: Scene) -> int:
    """A medium named by ``node``, or given inline (as the exporter writes volumes)."""
    if node.is_dict():
        scene.media.append(parse_medium(node, name=f"<inline medium {node.path}>"))
        return len(scene.media) - 1
    name = node.as_str()
    named = scene.media_named
    # the exporter refers to "<material> volume" and names the entry "<material>_volume"
    for candidate in (name, name.replace(" ", "_")):
        if candidate in named:
            return named[candidate]
    known = ", ".join(f"'{n}'" for n in named) or "none: the scene has no 'media'"
    node.fail(f"unknown medium '{name}' (known media: {known})")


def _resolve_interior(material: Material, scene: Scene) -> None:
    if material.interior_node is not None:
        material.interior_medium = _medium_index(material.interior_node, scene)


def parse_camera(node: Node) -> Camera:
    node.check_keys(
        {
            "transform",
            "vertical fov",
            "resolution",
            "focus distance",
            "aperture diameter",
            "aperture blades",
            "aperture rotation",
            "aperture ratio",
            "medium",
            "name",
            "type",
        }
    )
    camera_type = node.string("type", "perspective")
    if camera_type != "perspective":
        node.child("type").fail(f"unknown camera type '{camera_type}' (supported: perspective)")
    cam = Camera(parse_transform(node.get("transform")))
    cam.medium_node = node.get("medium")
    _check_extent(node.get("transform") or node, cam.to_world[:3, 3], "the camera's position")
    cam.vertical_fov = node.number("vertical fov", 90.0)
    if not 0.0 < cam.vertical_fov < 180.0:
        node.child("vertical fov").fail("vertical fov must be in (0, 180) degrees")
    if node.has("resolution"):
        res = node.child("resolution")
        values = res.as_vector(2) if res.is_list() else np.full(2, res.as_float())
        if np.any(values < 1) or np.any(values != np.round(values)) or np.any(values > 65536):
            res.fail("resolution must be two whole numbers in [1, 65536]")
        cam.width, cam.height = int(values[0]), int(values[1])
    cam.focus_distance = node.number("focus distance", 1.0)
    if cam.focus_distance <= 0.0:
        node.child("focus distance").fail("focus distance must be > 0")
    aperture = node.number("aperture diameter", 0.0)
    if aperture < 0.0:
        node.child("aperture diameter").fail("aperture diameter must be >= 0")
    cam.aperture_radius = aperture / 2.0
    cam.aperture_blades = node.integer("aperture blades", 0, lo=0, hi=1024)
    cam.aperture_rotation = node.number("aperture rotation", 0.0)
    cam.aperture_ratio = node.number("aperture ratio", 1.0)
    if cam.aperture_ratio <= 0.0:
        node.child("aperture ratio").fail("aperture ratio must be > 0")
    return cam


def parse_integrator(node: Node) -> Integrator:
    """darts' integrators and their keys: ``max bounces``, ``russian roulette``, ``power`` (the
    exponent of the power heuristic where MIS applies: 1 is the balance heuristic, darts'
    course scenes write 1), ``recursive`` (darts' choice of a recursive or iterative
    implementation: the same image, accepted), and pyrt's ``mis heuristic`` (``power`` = power
    2, ``balance`` = power 1)."""
    node.check_keys(
        {"type", "max bounces", "russian roulette", "mis heuristic", "power", "recursive"}
    )
    integrator = Integrator()
    type_name = node.string("type", "path tracer mis")
    if type_name not in INTEGRATORS:
        node.child("type").fail(
            f"unknown integrator '{type_name}' (supported: {', '.join(INTEGRATORS)})"
        )
    integrator.kind = INTEGRATORS[type_name]
    integrator.max_bounces = node.integer("max bounces", 64)
    if not 0 <= integrator.max_bounces <= 100000:
        node.child("max bounces").fail("max bounces must be in [0, 100000]")
    integrator.russian_roulette = node.boolean("russian roulette", True)
    node.boolean("recursive", False)
    heuristic = node.string("mis heuristic", "power")
    if heuristic not in ("power", "balance"):
        node.child("mis heuristic").fail("mis heuristic must be 'power' or 'balance'")
    integrator.mis_power = 2.0 if heuristic == "power" else 1.0
    if node.has("power"):
        power = node.number("power")
        if not 0.0 < power <= 16.0:
            node.child("power").fail(f"power must be in (0, 16], got {power:g}")
        if node.has("mis heuristic") and power != integrator.mis_power:
            node.child("power").fail(
                f"power {power:g} contradicts 'mis heuristic': '{heuristic}'; give one of them"
            )
        integrator.mis_power = power
    return integrator


SURFACE_KEYS = {
    "sphere": {"radius"},
    "quad": {"size"},
    "disk": {"radius"},
    "triangle": {"positions", "normals", "uvs"},
    "mesh": {"filename", "vertex colorspace", "material prefix"},
}


def _material_index(node: Node, scene: Scene, named: dict[str, int]) -> int:
    table = scene.material_table
    if table is None or table.named is not named:
        raise RuntimeError("surfaces are parsed while the scene's materials are")
    return table.reference(node.child("material"))


MAX_GROUP_DEPTH = 64


def parse_surface(
    node: Node,
    scene: Scene,
    named: dict[str, int],
    scene_dir: Path,
    parent: np.ndarray | None = None,
    depth: int = 0,
) -> None:
    """One entry of ``surfaces``; a ``group`` (darts: ``children``, a list of surfaces, and a
    ``transform`` applied after each child's own) adds its children. ``parent`` is the
    transform of the groups around the entry."""
    if parent is None:
        light = plain_point_light(node.value)
        if light is not None:
            scene.lights.append(light)
            return
    type_name = node.string("type")
    if type_name not in SURFACE_KEYS and type_name not in LIGHT_TYPES and type_name != "group":
        supported = ", ".join([*SURFACE_KEYS, "group", *LIGHT_TYPES])
        node.child("type").fail(f"unknown surface type '{type_name}' (supported: {supported})")
    m = parse_transform(node.get("transform"))
    if parent is not None:
        m = parent @ m
    if type_name == "group":
        node.check_keys({"type", "name", "transform", "children"})
        if depth >= MAX_GROUP_DEPTH:
            node.fail(f"groups nest deeper than {MAX_GROUP_DEPTH} levels")
        children = node.child("children")
        if not children.is_list():
            children.fail("a group's 'children' must be a list of surfaces")
        for child in children.items():
            parse_surface(child, scene, named, scene_dir, m, depth + 1)
        return
    if type_name in LIGHT_TYPES:
        light = parse_light(node, type_name, m)
        _check_extent(node.get("transform") or node, light.position, "the light's position")
        if light.radius > 0.0:  # 0 is a point; a sphere must not round to a point in float32
            _check_size(node.get("radius") or node, light.radius, "the light's radius")
        scene.lights.append(light)
        return
    node.check_keys({"type", "name", "transform", "material"} | SURFACE_KEYS[type_name])
    material = _material_index(node, scene, named)
    meshes_before = len(scene.meshes)
    _add_geometry(node, type_name, m, material, scene, scene_dir, named)
    _check_closed(node, type_name, scene, material, scene.meshes[meshes_before:])


_PLAIN_LIGHT_KEYS = frozenset({"type", "name", "transform", "power"})
_DOWN = (0.0, 0.0, -1.0)


def _plain_number(v) -> bool:
    return type(v) in (int, float) and math.isfinite(v) and abs(v) <= MAX_NUMBER


def plain_point_light(value) -> PunctualLight | None:
    """A point light of radius 0 at the top level whose transform is absent or one
    ``translate``, with plain numbers everywhere: what a scene of 1e5 lights is made of,
    parsed without the per-value Node and numpy work of parse_light (1e5 lights: 11 s there,
    see pyrt/stress.py). The same light as parse_light, bit for bit; anything else, errors
    included, returns None and takes the general path, which reports them."""
    if type(value) is not dict or value.get("type") != "point light":
        return None
    if not _PLAIN_LIGHT_KEYS.issuperset(value) or getattr(value, "duplicates", None):
        return None
    if "name" in value and type(value["name"]) is not str:
        return None
    power = value.get("power", 1.0)
    if type(power) is list:
        if len(power) != 3 or not all(_plain_number(c) and c >= 0 for c in power):
            return None
        rgb = [float(c) for c in power]
    elif _plain_number(power) and power >= 0:
        rgb = [float(power)] * 3
    else:
        return None
    position = [0.0, 0.0, 0.0]
    if "transform" in value:
        transform = value["transform"]
        if type(transform) is not dict or list(transform) != ["translate"]:
            return None
        t = transform["translate"]
        if type(t) is list:
            if len(t) != 3 or not all(_plain_number(c) for c in t):
                return None
            position = [0.0 + float(c) for c in t]  # as M (0, 0, 0, 1): -0.0 becomes 0.0
        elif _plain_number(t):
            position = [0.0 + float(t)] * 3
        else:
            return None
        if max(abs(c) for c in position) > MAX_COORDINATE:
            return None
    return PunctualLight(
        layout.LIGHT_POINT, np.array(rgb), np.array(position), np.array(_DOWN), 0.0
    )


def _check_closed(
    node: Node, type_name: str, scene: Scene, material: int, meshes: list[Mesh]
) -> None:
    """A material with an interior medium must bound a closed surface: a sphere, or the faces
    of a mesh that use it (a mesh file's usemtl group, or the whole file), whose every edge two
    (or an even number of) faces share. Such faces wound inwards (negative signed volume) are
    turned outwards, so that their normals tell inside from outside (kernels/volpath.cl enters
    a medium where a ray crosses against the normal)."""
    if type_name != "mesh":
        if type_name != "sphere" and scene.materials[material].interior_medium >= 0:
            name = scene.materials[material].name or "an inline material"
            node.child("material").fail(
                f"material '{name}' has an interior medium, which needs a closed surface; "
                f"a {type_name} is open"
            )
        return
    for mesh in meshes:
        if scene.materials[mesh.material].interior_medium < 0:
            continue
        name = scene.materials[mesh.material].name or "an inline material"
        open_edges = mesh_open_edges(mesh.positions, mesh.indices)
        if open_edges:
            faces = "this mesh has" if mesh.material == material else "its usemtl group has"
            node.child("filename").fail(
                f"material '{name}' has an interior medium, which needs a closed surface; "
                f"{faces} {open_edges} open edges (used by one face only)"
            )
        p = mesh.positions[mesh.indices]
        volume = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0
        if volume < 0.0:
            mesh.indices = np.ascontiguousarray(mesh.indices[:, ::-1])


def mesh_open_edges(positions: np.ndarray, indices: np.ndarray) -> int:
    """How many edges of a triangle mesh are used by an odd number of faces (vertices at the
    same position are one vertex: OBJ files split them by normal and uv)."""
    _, vertex = np.unique(positions, axis=0, return_inverse=True)
    faces = vertex.reshape(-1)[indices]
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.count_nonzero(counts % 2))


def _add_geometry(
    node: Node,
    type_name: str,
    m: np.ndarray,
    material: int,
    scene: Scene,
    scene_dir: Path,
    named: dict[str, int],
) -> None:
    if type_name in ("sphere", "quad", "disk"):
        if type_name == "sphere":
            shape = make_sphere(node, m, material)
        else:
            kind = layout.SHAPE_QUAD if type_name == "quad" else layout.SHAPE_DISK
            shape = make_planar(kind, node, m, material)
        where = node.get("transform") or node
        _check_extent(where, shape.center, "the shape's centre")
        if type_name == "sphere":
            _check_size(node.get("radius") or where, shape.radius, "the sphere's radius")
        else:
            for axis in (shape.axis_u, shape.axis_v):
                _check_size(node.get("size") or node.get("radius") or where, axis, "the shape")
        scene.shapes.append(shape)
        return
    if type_name == "triangle":
        mesh = make_triangle(node, m, material)
        if mesh.normals is not None and np.any(np.linalg.norm(mesh.normals, axis=1) == 0.0):
            node.child("normals").fail("a normal has zero length")
        meshes = [mesh]
    else:
        meshes = load_mesh(node, m, material, scene_dir, named)
    where = node.get("positions") or node.get("filename") or node
    for mesh in meshes:
        far = np.flatnonzero(np.abs(mesh.positions).max(axis=1) > MAX_COORDINATE)
        if len(far):
            where.fail(
                f"a vertex is at {mesh.positions[far[0]].tolist()} (after the transform), "
                f"beyond the supported range +-{MAX_COORDINATE:g}"
            )
    scene.meshes.extend(meshes)


# Geometry is stored and intersected in float32; squared distances must not overflow, and
# sizes must not round to zero. Far wider than the 1e-3 .. 1e5 scene scales pyrt is tested on.
MAX_COORDINATE = 1e15
MIN_SIZE = 1e-15
MAX_SAMPLES = 2**31 - 1


def _check_extent(node: Node, value: np.ndarray | float, what: str) -> None:
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if not np.all(np.isfinite(v)) or np.abs(v).max() > MAX_COORDINATE:
        node.fail(f"{what} ({_format(v)}) is beyond the supported range +-{MAX_COORDINATE:g}")


def _check_size(node: Node, value: np.ndarray | float, what: str) -> None:
    size = float(np.abs(np.atleast_1d(value)).max())
    if not MIN_SIZE <= size <= MAX_COORDINATE:
        node.fail(
            f"{what} has size {size:g} after its transform; "
            f"supported sizes are {MIN_SIZE:g} .. {MAX_COORDINATE:g}"
        )


def _format(v: np.ndarray) -> str:
    return ", ".join(f"{x:g}" for x in v)
