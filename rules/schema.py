"""Stage 2: the node tree must have the shape of a rule table.

The shape is defined once, by the JSON Schema shipped as package data
(``rules/schema.json``, printed by ``baliza schema``); editors can use the same
file to validate tables as people type. This module runs it and turns every
violation into a :class:`~rules.errors.SchemaError` at the right line, with
the allowed keys and a "did you mean" for unknown ones.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

import jsonschema

from baliza.rules.errors import SchemaError, did_you_mean
from baliza.rules.yamlnode import MapNode, Node, node_at, to_plain


@lru_cache(maxsize=1)
def table_schema() -> dict[str, Any]:
    """The JSON Schema of the rule-table format (draft 2020-12)."""
    text = resources.files("baliza.rules").joinpath("schema.json").read_text(encoding="utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def dotted(path: list[str | int] | tuple[Any, ...]) -> str:
    """``["states", "SEARCH", "speed"]`` -> ``"states.SEARCH.speed"``; ints as ``[i]``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


_TYPE_NAMES = {"object": "a mapping", "array": "a list", "string": "a string",
               "number": "a number", "boolean": "true or false", "integer": "an integer"}


_ALT_EXPR = "an expression (a number or a string such as 'W / 2')"


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "a list"
    return "a mapping"


def check_schema(root: Node) -> list[SchemaError]:
    """All schema violations of the document, each at its node."""
    data = to_plain(root)
    validator = jsonschema.Draft202012Validator(table_schema())
    errors: list[SchemaError] = []
    for err in validator.iter_errors(data):
        errors.extend(_convert(err, root))
    # one message per location and text
    unique: dict[tuple[Any, str], SchemaError] = {}
    for e in errors:
        unique.setdefault((e.loc, e.message), e)
    return list(unique.values())


def _convert(err: jsonschema.ValidationError, root: Node) -> list[SchemaError]:
    path = list(err.absolute_path)
    node = node_at(root, path)
    where = dotted(path)
    validator = err.validator
    schema = err.schema if isinstance(err.schema, dict) else {}
    if validator == "additionalProperties" and isinstance(node, MapNode):
        allowed = sorted(schema.get("properties", {}))
        out = []
        for key, _ in node.items:
            if key.value not in allowed:
                hint = did_you_mean(str(key.value), allowed)
                out.append(
                    SchemaError(
                        f"unknown key '{key.value}'{hint}; allowed: {', '.join(allowed)}",
                        key.loc,
                        dotted([*path, str(key.value)]),
                    )
                )
        return out
    if validator == "required":
        missing = [k for k in err.validator_value if not isinstance(err.instance, dict)
                   or k not in err.instance]
        return [SchemaError(f"missing required key '{k}'", node.loc, where) for k in missing]
    if validator == "propertyNames" and isinstance(node, MapNode):
        bad = str(err.instance) if not isinstance(err.instance, dict) else ""
        bad_key = next((k for k, _ in node.items if k.value == bad), None)
        return [
            SchemaError(
                f"'{bad}' is not a valid name (letters, digits and _, starting with a letter)",
                bad_key.loc if bad_key else node.loc,
                dotted([*path, bad]),
            )
        ]
    if validator == "pattern":
        return [SchemaError(
            f"{err.instance!r} is not a valid name (letters, digits, _ . -, starting with a "
            "letter)", node.loc, where)]
    if validator == "type":
        want = err.validator_value
        wants = [want] if isinstance(want, str) else list(want)
        names = " or ".join(_TYPE_NAMES.get(w, w) for w in wants)
        return [SchemaError(f"expected {names}, got {_describe(err.instance)}", node.loc, where)]
    if validator == "oneOf":
        branches = err.validator_value if isinstance(err.validator_value, list) else []
        obj = next((i for i, b in enumerate(branches)
                    if isinstance(b, dict) and b.get("type") == "object"), None)
        if obj is not None and isinstance(err.instance, dict):
            # the long form was meant (e.g. a register {init: ..., range: ...}):
            # report what is wrong inside it, not that it is no expression
            inner = [c for c in (err.context or []) if c.relative_schema_path
                     and c.relative_schema_path[0] == obj]
            if inner:
                return [x for c in inner for x in _convert(c, root)]
        if isinstance(err.instance, (dict, list)) or err.instance is None or err.instance == "":
            alts = [_ALT_EXPR]
            if obj is not None:
                required = list(branches[obj].get("required", []))
                keys = required + sorted(set(branches[obj].get("properties", {})) - set(required))
                alts.append(f"a mapping with {', '.join(keys)}")
            return [SchemaError(
                f"expected {' or '.join(alts)}, got {_describe(err.instance)}", node.loc, where)]
        inner = [c for c in (err.context or []) if c.validator != "type"]
        if inner:
            return [x for c in inner for x in _convert(c, root)]
        return [SchemaError(f"unexpected value {_describe(err.instance)}", node.loc, where)]
    if validator in ("minItems", "maxItems") and schema.get("description", "").startswith("[low"):
        return [SchemaError("a range is written [low, high]", node.loc, where)]
    if validator == "minProperties":
        return [SchemaError("must not be empty", node.loc, where)]
    return [SchemaError(err.message, node.loc, where)]
