"""Scenes: YAML files that say what to simulate, validated against the components' declared settings.

A scene names a ``solver`` and an ``effects:`` list; only those components (plus the core and,
if the scene has an ``emitter:`` section, the fountain emitter) contribute settings, and only they
run. Every other key is a structural part: ``boundaries`` (walls, sampled as boundary particles)
and ``fluid_blocks`` (fluid present at the start). Sections map to dotted keys: ``fluid:
{stiffness: 5e4}`` is the setting ``fluid.stiffness``, the same key ``sim.set`` and the ROS
parameters use.

Every problem is a ``SceneError`` naming the dotted key and what is allowed, never a traceback.
"""
from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ..settings import Setting, SettingError, SettingGroup, suggestion
from .effects import EFFECTS
from .emitters import FountainEmitter
from .kernels import KERNELS
from .solvers import SOLVERS


class SceneError(SettingError):
    """A scene could not be loaded: ``key`` names the offending entry, ``allowed`` what is allowed."""


#: settings every scene has (the particle pool, the fluid lattice, the time step)
CORE_SETTINGS = (
    Setting("domain.min", "float[]", [-1.0, -1.0, 0.0], "lower corner of the simulated box", unit="m",
            minimum=-1e4, maximum=1e4, length=3, live=False),
    Setting("domain.max", "float[]", [1.0, 1.0, 2.0], "upper corner of the simulated box", unit="m",
            minimum=-1e4, maximum=1e4, length=3, live=False),
    Setting("fluid.rest_density", "float", 1000.0, "rest density rho0", unit="kg/m^3", minimum=1.0, maximum=1e5),
    Setting("fluid.spacing", "float", 0.02, "particle spacing (rest distance)", unit="m",
            minimum=1e-4, maximum=10.0, live=False),
    Setting("fluid.kernel", "str", "cubic", "smoothing kernel", choices=tuple(KERNELS), live=False),
    Setting("fluid.support_factor", "float", 2.0, "kernel support radius in particle spacings",
            minimum=1.2, maximum=4.0, live=False),
    Setting("fluid.wall_gap", "float", 0.5,
            "how far off a wall surface the no-tunnelling guard stops a particle without pressure, in "
            "particle spacings (the centre of fluid resting on a wall sits half a spacing off it)",
            minimum=0.0, maximum=1.0),
    Setting("particles.max_count", "int", 20000, "most particles alive at once (the pool size)",
            minimum=1, maximum=50_000_000),
    Setting("particles.lifetime", "float", 5.0, "age at which an emitted particle is recycled", unit="s",
            minimum=0.0, maximum=1e6),
    Setting("time.cfl", "float", 0.4, "CFL factor: dt <= cfl * spacing / (sound speed + max speed)",
            minimum=1e-3, maximum=1.0),
    Setting("time.dt_max", "float", 0.002, "largest time step", unit="s", minimum=1e-7, maximum=0.1),
    Setting("time.step_speed", "str", "particle",
            "the speed the CFL condition divides by: particle (the fastest particle with a fluid or wall "
            "neighbour) or closing (the fastest speed at which a fluid or wall pair closes in, so that jets "
            "leaving a nozzle and spray flying apart take longer steps); either way a particle may move at "
            "most max(support_factor - 1 - cfl, cfl) spacings a step towards ones not yet its neighbours",
            choices=("particle", "closing")),
)

SOLVER_SETTING = Setting("solver", "str", "wcsph", "pressure solver", choices=tuple(SOLVERS), live=False)

#: geometry item schemas: type -> (required fields, optional fields), each field a Setting
_V3 = dict(kind="float[]", length=3, minimum=-1e4, maximum=1e4, unit="m")
BOUNDARY_TYPES = {
    "box": ((Setting("min", default=[0, 0, 0], description="lower corner", **_V3),
             Setting("max", default=[1, 1, 1], description="upper corner", **_V3)),
            (Setting("open_top", "bool", True, "leave the lid off"),)),
    "basin": ((Setting("center", default=[0, 0, 0], description="centre of the floor", **_V3),
               Setting("radius", "float", 0.5, "radius", unit="m", minimum=1e-4, maximum=1e4),
               Setting("height", "float", 0.3, "wall height", unit="m", minimum=1e-4, maximum=1e4)), ()),
    "nozzle": ((Setting("position", default=[0, 0, 0.3], description="centre of the column top", **_V3),
                Setting("radius", "float", 0.03, "radius", unit="m", minimum=1e-4, maximum=1e4),
                Setting("height", "float", 0.3, "column height below the top", unit="m", minimum=1e-4,
                        maximum=1e4)), ()),
}
BLOCK_TYPES = {
    "box": ((Setting("min", default=[0, 0, 0], description="lower corner", **_V3),
             Setting("max", default=[1, 1, 1], description="upper corner", **_V3)), ()),
    "basin": ((Setting("depth", "float", 0.1, "water depth in the scene's basin", unit="m", minimum=1e-4,
                       maximum=1e4),), ()),
}
STRUCTURE_KEYS = ("name", "description", "solver", "effects", "boundaries", "fluid_blocks")


def component_settings(solver: str, effects: list[str], has_emitter: bool) -> SettingGroup:
    """All settings of the components a scene uses, in a fixed order."""
    settings = list(CORE_SETTINGS) + list(SOLVERS[solver].SETTINGS)
    for name in effects:
        settings += EFFECTS[name].SETTINGS
    if has_emitter:
        settings += FountainEmitter.SETTINGS
    return SettingGroup(settings)


def _owner_of_unused(key: str) -> str:
    """Which component would own ``key`` (a setting or a section), for 'belongs to X, which this
    scene does not use'."""
    def owns(cls) -> bool:
        return any(s.key == key or s.key.startswith(key + ".") for s in cls.SETTINGS)

    for name, cls in SOLVERS.items():
        if owns(cls):
            return f"solver {name!r}"
    for name, cls in EFFECTS.items():
        if owns(cls):
            return f"effect {name!r} (add it to effects:)"
    if owns(FountainEmitter):
        return "the emitter (add an emitter: section)"
    return ""


def _all_top_level() -> set[str]:
    """Every top-level key any scene may have (for suggestions)."""
    keys = set(STRUCTURE_KEYS) | {s.key.split(".")[0] for s in CORE_SETTINGS} | {"emitter"}
    for cls in list(SOLVERS.values()) + list(EFFECTS.values()):
        keys |= {s.key.split(".")[0] for s in cls.SETTINGS}
    return keys


class Scene:
    """A validated scene. ``values`` maps every dotted setting key of its components to its value."""

    def __init__(self, name: str, description: str, solver: str, effects: list[str], has_emitter: bool,
                 values: dict[str, Any], boundaries: list[dict], fluid_blocks: list[dict]):
        self.name = name
        self.description = description
        self.solver = solver
        self.effects = list(effects)
        self.has_emitter = has_emitter
        self.values = values
        self.boundaries = boundaries
        self.fluid_blocks = fluid_blocks

    # ------------------------------------------------------------------ loading
    @staticmethod
    def builtin_names() -> list[str]:
        folder = resources.files("fountain_sim") / "scenes"
        return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))

    @classmethod
    def load(cls, name_or_path: str | Path) -> "Scene":
        """A built-in scene by name ('fountain'), or a YAML file by path."""
        text_name = str(name_or_path)
        if text_name in cls.builtin_names():
            text = (resources.files("fountain_sim") / "scenes" / f"{text_name}.yaml").read_text()
            return cls.from_yaml(text, source=text_name)
        path = Path(text_name)
        if not path.is_file():
            names = cls.builtin_names()
            raise SceneError("scene", f"no built-in scene or file named {text_name!r}{suggestion(text_name, names)}",
                             ", ".join(names) + ", or a path to a .yaml file")
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError("scene", f"cannot read {text_name}: {e}") from None
        return cls.from_yaml(text, source=text_name)

    @classmethod
    def from_yaml(cls, text: str, source: str = "<yaml>") -> "Scene":
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise SceneError("scene", f"{source} is not valid YAML: {str(e).splitlines()[0]}"
                             f"{_yaml_position(e)}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> "Scene":
        if not isinstance(data, dict):
            raise SceneError("scene", f"{source} must be a mapping of sections, got {type(data).__name__}",
                             ", ".join(STRUCTURE_KEYS) + " and setting sections")
        data = copy.deepcopy(data)
        for key in data:
            if not isinstance(key, str):
                raise SceneError(str(key), "keys must be strings")
        name = _str(data, "name", source)
        description = _str(data, "description", "")
        solver = _validate(SettingGroup([SOLVER_SETTING]), "solver", data.get("solver", SOLVER_SETTING.default))
        effects = _effects(data.get("effects", []))
        has_emitter = "emitter" in data
        group = component_settings(solver, effects, has_emitter)
        values = group.defaults()
        sections = {s.key.split(".")[0] for s in group}
        known_top = set(STRUCTURE_KEYS) | sections | {s.key for s in group if "." not in s.key}
        for key, val in data.items():
            if key in STRUCTURE_KEYS or val is None and key not in group:
                continue  # an empty section (``floor:`` with nothing under it, or removed by an override)
            if key not in known_top:
                _unknown(key, known_top, _all_top_level())
            if key in group:  # a top-level setting such as ``gravity``
                values[key] = _validate(group, key, val)
                continue
            if not isinstance(val, dict):
                raise SceneError(key, f"must be a mapping of settings, got {type(val).__name__}",
                                 ", ".join(k for k in group.keys() if k.startswith(key + ".")))
            for sub, subval in val.items():
                dotted = f"{key}.{sub}"
                if dotted not in group:
                    _unknown(dotted, group.keys())
                values[dotted] = _validate(group, dotted, subval)
        boundaries = _items(data.get("boundaries", []), "boundaries", BOUNDARY_TYPES)
        blocks = _items(data.get("fluid_blocks", []), "fluid_blocks", BLOCK_TYPES)
        scene = cls(name, description, solver, effects, has_emitter, values, boundaries, blocks)
        scene._check_consistency()
        return scene

    def _check_consistency(self) -> None:
        lo, hi = self.values["domain.min"], self.values["domain.max"]
        for a in range(3):
            if not hi[a] > lo[a]:
                raise SceneError("domain.max", f"must exceed domain.min on every axis (axis {a}: "
                                 f"{hi[a]:g} <= {lo[a]:g})", "max > min")
        for i, block in enumerate(self.fluid_blocks):
            if block["type"] == "basin" and not any(b["type"] == "basin" for b in self.boundaries):
                raise SceneError(f"fluid_blocks[{i}].type", "a basin fill needs a basin in boundaries:",
                                 "box, or add a basin boundary")
            if block["type"] == "box" and not all(block["max"][a] > block["min"][a] for a in range(3)):
                raise SceneError(f"fluid_blocks[{i}].max", "must exceed min on every axis", "max > min")
        cells = 1.0
        support = self.values["fluid.spacing"] * self.values["fluid.support_factor"]
        for a in range(3):
            cells *= math.ceil((hi[a] - lo[a]) / support)
        if cells > 2e8:
            raise SceneError("fluid.spacing", f"the domain would need {cells:.3g} grid cells",
                             "a coarser spacing or a smaller domain (at most 2e8 cells)")

    # ------------------------------------------------------------------ derived scenes
    def settings(self) -> SettingGroup:
        return component_settings(self.solver, self.effects, self.has_emitter)

    def with_overrides(self, overrides: dict[str, Any]) -> "Scene":
        """A new scene with dotted keys replaced (also ``solver`` and ``effects``), fully revalidated.

        Used by sweeps (spacing, kernel, solver) and by anything that must change a reset-only value.
        """
        data = self.to_dict()
        for key, val in overrides.items():
            if key in ("solver", "effects", "name", "description", "boundaries", "fluid_blocks"):
                data[key] = val
            elif "." in key:
                section, sub = key.split(".", 1)
                if not isinstance(data.get(section), dict):
                    data[section] = {}
                data[section][sub] = val
            else:
                data[key] = val
        return Scene.from_dict(data, source=self.name)

    def with_solver(self, solver: Any, overrides: dict[str, Any] | None = None) -> "Scene":
        """This scene run by ``solver``, with dotted ``overrides``: the settings only the old solver
        declared are dropped (the new one would reject them: a WCSPH stiffness means nothing to DFSPH),
        every other value stays. An override the new scene does not declare is an error, so a renamed
        setting cannot silently leave a case unchanged."""
        solver = _validate(SettingGroup([SOLVER_SETTING]), "solver", solver)
        keep = component_settings(solver, self.effects, self.has_emitter)
        for key in overrides or {}:
            if key not in keep:
                raise SceneError(key, f"is not a setting of solver {solver!r} in scene {self.name!r}",
                                 ", ".join(keep.keys()))
        data = self.to_dict()
        data["solver"] = solver
        for section in list(data):
            if isinstance(data[section], dict) and section != "emitter":
                for sub in list(data[section]):
                    if f"{section}.{sub}" not in keep:
                        del data[section][sub]
                if not data[section]:
                    del data[section]
        scene = Scene.from_dict(data, source=f"{self.name} ({solver})")
        return scene.with_overrides(overrides) if overrides else scene

    def to_dict(self) -> dict:
        """The scene as a nested mapping (what ``from_dict`` reads back)."""
        data: dict[str, Any] = {"name": self.name, "description": self.description, "solver": self.solver,
                                "effects": list(self.effects)}
        for key, val in self.values.items():
            if "." in key:
                section, sub = key.split(".", 1)
                data.setdefault(section, {})[sub] = copy.deepcopy(val)
            else:
                data[key] = copy.deepcopy(val)
        if self.has_emitter:
            data.setdefault("emitter", {})
        data["boundaries"] = copy.deepcopy(self.boundaries)
        data["fluid_blocks"] = copy.deepcopy(self.fluid_blocks)
        return data

    def __repr__(self) -> str:
        return f"Scene({self.name!r}, solver={self.solver!r}, effects={self.effects})"


# ---------------------------------------------------------------------- helpers
def _str(data: dict, key: str, default: str) -> str:
    val = data.get(key, default)
    if not isinstance(val, str):
        raise SceneError(key, f"expected a string, got {type(val).__name__}", "a string")
    return val


def _effects(val: Any) -> list[str]:
    if val is None:
        return []
    if not isinstance(val, list):
        raise SceneError("effects", f"expected a list of effect names, got {type(val).__name__}",
                         ", ".join(EFFECTS))
    out = []
    for i, name in enumerate(val):
        if not isinstance(name, str) or name not in EFFECTS:
            raise SceneError(f"effects[{i}]", f"unknown effect {name!r}{suggestion(str(name), EFFECTS)}",
                             ", ".join(EFFECTS))
        if name in out:
            raise SceneError(f"effects[{i}]", f"{name!r} is listed twice", "each effect once")
        out.append(name)
    return out


def _validate(group: SettingGroup, key: str, val: Any) -> Any:
    try:
        return group.validate(key, val)
    except SceneError:
        raise
    except SettingError as e:
        raise _as_scene_error(e) from None


def _as_scene_error(e: SettingError, key: str | None = None) -> SceneError:
    """The same rejection as a SceneError (optionally under a longer dotted key)."""
    message = str(e)[len(e.key) + 2:]
    suffix = f" (allowed: {e.allowed})"
    if e.allowed and message.endswith(suffix):
        message = message[: -len(suffix)]
    return SceneError(key or e.key, message, e.allowed)


def _unknown(key: str, candidates, suggest_from=None) -> None:
    owner = _owner_of_unused(key)
    if owner:
        raise SceneError(key, f"belongs to {owner}, which this scene does not use")
    raise SceneError(key, f"unknown key{suggestion(key, suggest_from or candidates)}", ", ".join(sorted(candidates)))


def _items(val: Any, section: str, types: dict) -> list[dict]:
    if val is None:
        return []
    if not isinstance(val, list):
        raise SceneError(section, f"expected a list, got {type(val).__name__}", "a list of {type: ...} items")
    out = []
    for i, item in enumerate(val):
        where = f"{section}[{i}]"
        if not isinstance(item, dict):
            raise SceneError(where, f"expected a mapping, got {type(item).__name__}", "{type: ..., ...}")
        kind = item.get("type")
        if not isinstance(kind, str) or kind not in types:
            raise SceneError(f"{where}.type", f"unknown type {kind!r}{suggestion(str(kind), types)}",
                             " | ".join(types))
        required, optional = types[kind]
        fields = {s.key: s for s in required + optional}
        result = {"type": kind}
        for key, sub in item.items():
            if key == "type":
                continue
            if key not in fields:
                raise SceneError(f"{where}.{key}", f"unknown field for a {kind}{suggestion(str(key), fields)}",
                                 ", ".join(fields))
            try:
                result[key] = fields[key].validate(sub)
            except SettingError as e:
                raise _as_scene_error(e, f"{where}.{e.key}") from None
        for s in required:
            if s.key not in result:
                raise SceneError(f"{where}.{s.key}", f"missing for a {kind}", s.allowed())
        for s in optional:
            result.setdefault(s.key, s.default)
        out.append(result)
    return out


def _yaml_position(e: yaml.YAMLError) -> str:
    mark = getattr(e, "problem_mark", None)
    return f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
