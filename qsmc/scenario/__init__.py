"""Scenario files: safe YAML loading with line numbers, pydantic models, defaults, `--set` overrides.

Every problem raises `ScenarioError`, whose text is one line naming the file, line, column and key:
``scenarios/x.yaml:12:5: faults.rotor_speed[1].delta: expected a number, got 'abc'``.
No scenario string is ever evaluated: values are YAML scalars checked against the models.

The package, by concern: `composing` (the safe YAML composer), `validating` (plain data through the models of
qsmc/config.py, each pydantic error mapped back to its YAML node), `registered` (the models of the registry-keyed
blocks), `loading` (file to Scenario), `overrides` (--set), `semantics` (cross-field checks), `docs` (generated
tables); the YAML rules are `qsmc.spec`. Everything is importable from here, as before.
"""

from __future__ import annotations

from ..spec import (  # noqa: F401  (scenario.ScenarioError, ... as before)
    _NULL_TAG, _STD_TAGS, MAX_DEPTH, Loc, ScenarioError, _fail, _is_null, _join, _loc, _Refused, _show, one_line,
)
from .docs import DOC_BEGIN, DOC_END, json_schema, json_schema_text, reference_table, update_doc  # noqa: F401
from .loading import *  # noqa: F401,F403
from .loading import _check_tree, _compose, _compose_yaml  # noqa: F401
from .overrides import _apply_set, _copy_tree, _get_child, _parse_set, _put_child, apply_overrides, schema_at  # noqa: F401
from .schema import *  # noqa: F401,F403
from .schema import _V  # noqa: F401
from .semantics import _check_semantics, _node_at, _size, available_memory  # noqa: F401
from . import registered as _registered
from .registered import controller_gains  # noqa: F401

_registered.bind()  # qsmc.config's open sections check their keys against the registries
