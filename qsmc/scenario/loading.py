"""Loading a scenario: read the file, compose it safely, apply `--set` overrides, check it against the
schema and the semantics, and return a frozen `Scenario`."""

from __future__ import annotations

import dataclasses
import difflib
import stat
from dataclasses import dataclass
from pathlib import Path

from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .. import resources
from ..airframes import PRESETS, preset_gains_file
from ..controllers import registry
from ..config import PRESET_NAMES, ScenarioConfig, as_input, plain
from ..spec import Loc, ScenarioError, _fail, _join, _loc, _show

from .composing import _check_tree, _compose, _compose_yaml  # noqa: F401  (scenario._compose, ... as before)
from .overrides import _get_child, apply_overrides
from .registered import controller_model
from .schema import MAX_FILE_BYTES, MAX_GAINS_FILE_BYTES
from .semantics import _check_semantics
from .validating import to_data, validate


# --------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: `cfg` is the validated configuration, read-only (`qsmc.config.ScenarioConfig`, a frozen
    pydantic model), every default filled in (from the models, where each default is written once)."""

    path: Path
    name: str
    text: str
    cfg: ScenarioConfig
    overrides: tuple[str, ...] = ()  # the --set items applied to `text`, in order


def for_controller(sc: Scenario, kind: str) -> Scenario:
    """`sc` flown by controller `kind`: its gains are the scenario's compare.gains.<kind> (registered
    defaults where the file gives none), or the controller block itself when `kind` is already the
    scenario's controller. Raises KeyError for a kind the registry does not know."""
    registry.get(kind)
    if kind == sc.cfg["controller"]["kind"]:
        return sc
    return dataclasses.replace(sc, cfg=sc.cfg.replace(controller={"kind": kind, **sc.cfg.compare.gains[kind]}))


def load(path: str | Path, overrides: list[str] = ()) -> Scenario:
    """Read, check and complete a scenario file; raises ScenarioError with a one-line message."""
    path = Path(path)
    return loads(read_text(path), str(path), overrides, path)


def read_text(path: Path, what: str = "scenario") -> str:
    """The text of a small UTF-8 YAML file (a `what` file); every problem is a one-line ScenarioError."""
    file = str(path)
    too_big = f"{file}: the file is larger than {MAX_FILE_BYTES // 1000} kB; a {what} is a small YAML file"
    try:
        st = path.stat()  # follows symlinks: a link to a directory is a directory
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"{file}: is a directory, expected a {what} .yaml file")
        if not stat.S_ISREG(st.st_mode):  # a FIFO would block, /dev/zero would never end
            raise ScenarioError(f"{file}: is not a regular file (a device, pipe or socket); expected a {what} .yaml file")
        if st.st_size > MAX_FILE_BYTES:
            raise ScenarioError(too_big)
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except (FileNotFoundError, NotADirectoryError):
        broken = " (a symbolic link to nothing)" if path.is_symlink() else ""
        raise ScenarioError(f"{file}: no such file{broken}") from None
    except PermissionError:
        raise ScenarioError(f"{file}: cannot read: permission denied") from None
    except OSError as e:
        raise ScenarioError(f"{file}: cannot read: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(too_big)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        col = e.start - (raw.rfind(b"\n", 0, e.start) + 1) + 1
        raise ScenarioError(f"{file}:{line}:{col}: the file is not valid UTF-8 text (byte 0x{raw[e.start]:02x}); "
                            "save it as UTF-8") from None
    return text


def loads(text: str, file: str = "<scenario>", overrides: list[str] = (), path: Path | None = None) -> Scenario:
    return resolve(compose(text, file), text, file, overrides, path)


def compose(text: str, file: str = "<scenario>") -> MappingNode:
    """The YAML tree of a scenario's text, checked for what a scenario may contain (not yet for the schema)."""
    if not text.strip():
        raise ScenarioError(f"{file}: the file is empty; expected a mapping of scenario keys")
    return _compose(text, file)


def resolve(root: MappingNode, text: str, file: str = "<scenario>", overrides: list[str] | tuple[str, ...] = (),
            path: Path | None = None, applied: tuple[str, ...] = ()) -> Scenario:
    """The scenario of a composed tree (`compose`) with `overrides` applied; `root` itself is not changed, so
    one composed file serves many resolutions (qsmc sweep). `applied`: the overrides already applied to
    `root` (`apply_overrides`), recorded before `overrides` in the Scenario."""
    root = apply_overrides(root, overrides)
    overrides = (*applied, *overrides)
    _apply_preset(root, file)
    path = path or Path(file)
    data = to_data(root, file)
    _resolve_files(data, root, file)
    cfg = validate(ScenarioConfig, data, root, file)
    name = cfg.name or path.stem
    if _has_gains_files(cfg):  # the checked values with the gains files' values, checked again
        d = as_input(cfg)
        _apply_gains_files(d, root, file, path)
        _apply_preset_gains(d, root, file)
        cfg = validate(ScenarioConfig, d, root, file)
    if cfg.name is None:
        cfg = cfg.model_copy(update={"name": name})
    _check_semantics(plain(cfg), root, file)
    return Scenario(path=path, name=name, text=text, cfg=cfg, overrides=tuple(overrides))


def _has_gains_files(cfg: ScenarioConfig) -> bool:
    from ..airframes import PRESET_GAINS

    return (cfg.controller.gains_file is not None or cfg.vehicle.preset in PRESET_GAINS
            or any(g.gains_file is not None for g in cfg.compare.gains.values()))


def _resolve_files(data: dict, root: Node, file: str) -> None:
    """A controller option that is a file (its field says ``file``) is relative to the scenario file (to the current
    directory when given by --set): made absolute here, before its own check. Where no such file is and the field
    says ``shipped``, a bare name names a shipped one (``path: hover_loe_ppo``, `resources.shipped`)."""
    blocks = [(["controller"], (data.get("controller") or {}).get("kind", "proposed"))]
    gains = (data.get("compare") or {}).get("gains") or {}
    blocks += [(["compare", "gains", k], k) for k in gains if isinstance(gains, dict)]
    for where, kind in blocks:
        model = controller_model(kind) if isinstance(kind, str) else None
        if model is None:
            continue
        for k, f in model.model_fields.items():
            if not (isinstance(f.json_schema_extra, dict) and f.json_schema_extra.get("file")):
                continue
            block = data
            for w in where:
                block = block.get(w) if isinstance(block, dict) else None
            ref = block.get(k) if isinstance(block, dict) else None
            node = _exact_node(root, where + [k])
            if not isinstance(ref, str) or node is None or Path(ref).is_absolute():
                continue
            full = ref if node.start_mark.name.startswith("--set") else str(Path(file).parent / ref)
            shipped = f.json_schema_extra.get("shipped")
            if shipped and not Path(full).exists():  # a bare name: a shipped file (qsmc.resources), e.g. hover_loe_ppo
                full = resources.shipped(shipped, ref) or full
            block[k] = full


def with_overrides(sc: Scenario, overrides: list[str] | tuple[str, ...]) -> Scenario:
    """`sc` with more ``--set`` items, validated as if given on the command line after its own."""
    return loads(sc.text, str(sc.path), (*sc.overrides, *overrides), sc.path)


def _exact_node(root: Node, parts: list[str]) -> Node | None:
    node: Node | None = root
    for p in parts:
        if not isinstance(node, MappingNode):
            return None
        node = next((v for k, v in node.value if k.value == p), None)
    return node


def _apply_gains_files(cfg: dict, root: Node, file: str, path: Path) -> None:
    """Fill each gain block that names a ``gains_file`` with the file's values (those a --set gave stay).

    Precedence, lowest first: the registered defaults, the keys written in the scenario, the gains file,
    --set. A gains file is YAML: ``kind`` (which controller), ``gains`` ({block: {gain: value}}, checked
    against the registry as the scenario's own gains), and an optional free-text ``source``.
    """
    blocks = [(cfg["controller"]["kind"], cfg["controller"], ["controller"])]
    blocks += [(k, g, ["compare", "gains", k]) for k, g in cfg["compare"]["gains"].items()]
    for kind, gains, where in blocks:
        ref = gains.get("gains_file")
        if ref is None:
            continue
        node = _exact_node(root, where + ["gains_file"])
        from_set = node is not None and node.start_mark.name.startswith("--set")
        loc = _loc(node, file) if node is not None else Loc(file, 0, 0)
        key = ".".join(where + ["gains_file"])
        gpath = Path(ref) if from_set or Path(ref).is_absolute() else path.parent / ref
        values = _read_gains_file(gpath, kind, f"{loc}: {key}")
        for (b, k), v in values.items():
            g = _exact_node(root, where + [b, k])
            if g is None or not g.start_mark.name.startswith("--set"):
                gains[b][k] = v
        gains["gains_file"] = str(gpath)


def _apply_preset_gains(cfg: dict, root: Node, file: str) -> None:
    """A preset the registered default gains do not fly (airframes.PRESET_GAINS) brings its own: each gain block
    that names no ``gains_file`` takes every gain the scenario (or --set) does not give from the preset's tuned
    file, tuned/<preset>/<kind>.yaml, which it then names as its ``gains_file``. Precedence, lowest first: the
    registered defaults, the preset's gains, the keys written in the scenario, --set. Flying the preset with a
    controller that has no tuned gains for it, and no gains of the scenario's own, is refused (one line): its
    default gains would crash the vehicle."""
    preset = cfg["vehicle"]["preset"]
    blocks = [(cfg["controller"]["kind"], cfg["controller"], ["controller"])]
    blocks += [(k, g, ["compare", "gains", k]) for k, g in cfg["compare"]["gains"].items()]
    for kind, gains, where in blocks:
        gpath = preset_gains_file(preset, kind)
        if gpath is None or gains.get("gains_file") is not None:
            continue
        if not gpath.is_file():
            own = any(_exact_node(root, where + [b, k]) is not None for b, block in gains.items()
                      if isinstance(block, dict) for k in block)
            if where == ["controller"] and not own:
                node = _exact_node(root, ["vehicle", "preset"])
                loc = _loc(node, file) if node is not None else Loc(file, 0, 0)
                raise _fail(loc, "vehicle.preset", f"{preset} has no tuned gains of {kind} ({gpath} does not exist) "
                            f"and {kind}'s default gains, made for the paper's vehicle, crash it: give "
                            f"controller.gains_file, or tune them (qsmc tune tuned/{preset}/train.yaml "
                            f"--controller {kind})")
            continue
        values = _read_gains_file(gpath, kind, f"{file}: vehicle.preset {preset}")
        for (b, k), v in values.items():
            if _exact_node(root, where + [b, k]) is None:
                gains[b][k] = v
        gains["gains_file"] = str(gpath)


def _read_gains_file(gpath: Path, kind: str, who: str) -> dict[tuple[str, str], float]:
    """The values of a gains file for controller `kind`; one-line ScenarioError naming the file and key."""
    g = str(gpath)
    try:
        st = gpath.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(f"{who}: {g} is not a regular file")
        if st.st_size > MAX_GAINS_FILE_BYTES:
            raise ScenarioError(f"{who}: {g} is larger than {MAX_GAINS_FILE_BYTES // 1000} kB; a gains file is small")
        text = gpath.read_bytes().decode("utf-8")
    except (FileNotFoundError, NotADirectoryError):
        raise ScenarioError(f"{who}: {g}: no such file") from None
    except PermissionError:
        raise ScenarioError(f"{who}: {g}: cannot read: permission denied") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{g}: the file is not valid UTF-8 text") from None
    except OSError as e:
        raise ScenarioError(f"{who}: {g}: cannot read: {e.strerror or e}") from None
    root = _compose(text, g)
    top = {k.value: (k, v) for k, v in root.value}
    for k, _ in top.values():
        if k.value not in ("kind", "gains", "source"):
            raise _fail(_loc(k, g), k.value, "unknown key; allowed: kind, gains, source")
    for need in ("kind", "gains"):
        if need not in top:
            raise ScenarioError(f"{g}: {need}: required key is missing")
    for k in ("kind", "source"):
        if k in top and not (isinstance(top[k][1], ScalarNode) and top[k][1].tag == "tag:yaml.org,2002:str"):
            raise _fail(_loc(top[k][1], g), k, f"expected a string, got {_show(top[k][1])}")
    have = top["kind"][1].value
    if have != kind:
        raise _fail(_loc(top["kind"][1], g), "kind", f"the file holds gains of {have!r}, but it is named for "
                    f"controller {kind!r} ({who.rsplit(': ', 1)[-1]})")
    model = controller_model(kind)
    gnode = top["gains"][1]
    if not isinstance(gnode, MappingNode):
        raise _fail(_loc(gnode, g), "gains", f"expected a mapping of gain blocks, got {_show(gnode)}")
    blocks = {b: f for b, f in model.model_fields.items() if getattr(f.annotation, "OPEN", None) is not None}
    out: dict[tuple[str, str], float] = {}
    for bk, bv in gnode.value:
        bpath = _join("gains", bk.value)
        if bk.value not in blocks:
            hint = difflib.get_close_matches(bk.value, list(blocks), 1)
            raise _fail(_loc(bk, g), bpath, f"no gain block {bk.value!r} for {kind}"
                        + (f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(blocks)}"))
        if not isinstance(bv, MappingNode):
            raise _fail(_loc(bv, g), bpath, f"expected a mapping of gains, got {_show(bv)}")
        bmodel = blocks[bk.value].annotation
        for gk, gv in bv.value:
            kpath = _join(bpath, gk.value)
            if gk.value not in bmodel.model_fields:
                hint = difflib.get_close_matches(gk.value, list(bmodel.model_fields), 1)
                raise _fail(_loc(gk, g), kpath, "unknown gain"
                            + (f"; did you mean {hint[0]!r}?" if hint else
                               f"; allowed: {', '.join(bmodel.model_fields)}"))
        checked = validate(bmodel, to_data(bv, g, bpath), bv, g, ("gains", bk.value))
        for gk, _ in bv.value:
            out[(bk.value, gk.value)] = checked[gk.value]
    return out


def _apply_preset(root: MappingNode, file: str) -> None:
    """``vehicle.preset: name`` fills in every vehicle key the file (or --set) does not give, from airframes.PRESETS.

    Done on the composed file before the schema check, so a preset value is checked like a written one
    and every message still names a line (the preset's)."""
    vehicle = _get_child(root, "vehicle")
    if not isinstance(vehicle, MappingNode):
        return
    pnode = _get_child(vehicle, "preset")
    if pnode is None:
        return
    name = pnode.value if isinstance(pnode, ScalarNode) and pnode.tag == "tag:yaml.org,2002:str" else None
    if name not in PRESET_NAMES:
        return  # the model says why
    mark = pnode.start_mark
    given = {k.value for k, _ in vehicle.value}

    def node(v: object) -> Node:
        if isinstance(v, dict):
            return MappingNode("tag:yaml.org,2002:map", [(ScalarNode("tag:yaml.org,2002:str", k, mark, mark), node(x))
                                                         for k, x in v.items()], mark, mark)
        if isinstance(v, tuple):
            return SequenceNode("tag:yaml.org,2002:seq", [node(x) for x in v], mark, mark)
        if isinstance(v, str):
            return ScalarNode("tag:yaml.org,2002:str", v, mark, mark)
        return ScalarNode("tag:yaml.org,2002:float", repr(float(v)), mark, mark)

    for key, value in PRESETS[name].items():
        if key not in given:
            vehicle.value.append((ScalarNode("tag:yaml.org,2002:str", key, mark, mark), node(value)))
