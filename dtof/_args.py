"""Argument helpers shared by the ``dtof`` subcommands (stdlib only).

- :func:`frames_type`, :func:`positive_int`, :func:`non_negative_int`, :data:`FRAMES_HELP`: the
  argparse types the library's entry scripts share (:mod:`frameio.command`), re-exported.
- :func:`add_config_flags` / :func:`config_from_flags`: flags generated from a frozen config
  dataclass, with the help text taken from the docstring under each field, so that a default and
  its description live in one place (the dataclass).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import typing

from frameio.command import FRAMES_HELP, frames_type, non_negative_int, positive_int  # noqa: F401


def key_value_type(text: str) -> tuple[str, object]:
    """argparse ``type=``: ``KEY=VALUE``, the value parsed as JSON when it is JSON (numbers, lists,
    true/false), else kept as the string."""
    import json

    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


def add_format_option_flag(parser: argparse.ArgumentParser, examples: str) -> None:
    """``--option KEY=VALUE`` (repeatable) of the dataset importers and exporters: the format's own
    settings (``docs/datasets.md``), collected as ``args.option`` = [(key, value), ...]."""
    parser.add_argument(
        "--option",
        action="append",
        type=key_value_type,
        default=[],
        metavar="KEY=VALUE",
        help=f"format option, repeatable (e.g. {examples})",
    )


def add_network_flags(parser: argparse.ArgumentParser) -> None:
    """``--device``, ``--rgb-tokens``, ``--depth-tokens``, ``--amp`` and ``--working-size``: how a
    trained checkpoint runs in ``dtof eval`` and ``dtof infer``."""
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda (default auto)")
    parser.add_argument("--rgb-tokens", type=int, help="RGB tokens (default: top of the training range)")
    parser.add_argument("--depth-tokens", type=int, help="depth tokens (default: top of the training range)")
    parser.add_argument(
        "--amp",
        choices=("auto", "fp16", "bf16", "off"),
        default="auto",
        help="autocast of the network on CUDA (auto = fp16, as the paper's timings; ignored on CPU)",
    )
    parser.add_argument(
        "--working-size",
        type=non_negative_int,
        metavar="PX",
        help="longer image side the network runs at; larger inputs are area-downscaled and the "
        "prediction resized back (default: the size the checkpoint was trained for, e.g. 160 for "
        "models/small-cpu.pt, else the input's own; 0 = the input's own)",
    )


def network_options(args: argparse.Namespace) -> dict:
    """The :func:`add_network_flags` flags as the keyword arguments of the trainer's checkpoint
    runners (``rgb_tokens``, ``depth_tokens``, ``amp``, ``working_max_side`` in pixels); the
    ``--device`` each command passes itself."""
    return {
        "rgb_tokens": args.rgb_tokens,
        "depth_tokens": args.depth_tokens,
        "amp": args.amp,
        "working_max_side": args.working_size,
    }


def field_docs(cls) -> dict[str, str]:
    """``{field name: docstring}`` of a dataclass whose fields carry a string literal under them."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        body = tree.body[0].body
        for node, nxt in zip(body, body[1:]):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def field_help(cls, name: str) -> str:
    """Help text of dataclass field ``name``: its docstring and its default (argparse-escaped)."""
    field = {f.name: f for f in dataclasses.fields(cls)}[name]
    default = field.default
    if isinstance(default, tuple):
        default = ",".join(str(v) for v in default)
    text = field_docs(cls).get(name, name) + ("" if default is None else f" (default {default})")
    return text.replace("%", "%%")


def _scalar_type(cls, name: str):
    """int, float, str or bool for a field annotated so (``X | None`` too), else None."""
    hint = typing.get_type_hints(cls)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return args[0] if len(args) == 1 and args[0] in (int, float, str, bool) else None


def add_config_flags(
    parser: argparse.ArgumentParser,
    cls,
    names: typing.Iterable[str] | None = None,
    choices: dict[str, typing.Sequence] | None = None,
) -> None:
    """Add ``--field-name`` for each scalar field of dataclass ``cls`` in ``names`` (default all
    scalar fields), typed by the annotation, with the field's docstring and default as help;
    ``choices``: allowed values per field name. The flags default to None (= keep the dataclass
    default); see :func:`config_from_flags`."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in names if names is not None else fields:
        if name not in fields:
            raise ValueError(f"{cls.__name__} has no field {name!r}")
        kind = _scalar_type(cls, name)
        if kind is None:
            if names is None:
                continue
            raise ValueError(f"{cls.__name__}.{name} is not an int, float, str or bool field")
        help_text = field_help(cls, name)
        flag = "--" + name.replace("_", "-")
        if kind is bool:
            action = argparse.BooleanOptionalAction
            parser.add_argument(flag, dest=name, action=action, default=None, help=help_text)
        else:
            allowed = (choices or {}).get(name)
            metavar = None if allowed else {int: "N", float: "X", str: "TEXT"}[kind]
            parser.add_argument(
                flag, dest=name, type=kind, default=None, metavar=metavar, choices=allowed, help=help_text
            )


def config_from_flags(cls, args: argparse.Namespace, names: typing.Iterable[str], base=None, **extra):
    """``base`` (default ``cls()``) with the fields in ``names`` whose flag was given replaced,
    plus the ``extra`` field values."""
    base = cls() if base is None else base
    given = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    return dataclasses.replace(base, **given, **extra)


def intrinsics_type(text: str):
    """argparse ``type=``: ``"fx,fy,cx,cy"`` (pixels, positive finite focal lengths) -> 3x3 K
    (numpy float64)."""
    import math

    from frameio.camera import intrinsics

    try:
        fx, fy, cx, cy = (float(v) for v in text.split(","))
    except ValueError:
        msg = f"--K must be fx,fy,cx,cy (four numbers in pixels), got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if not (fx > 0 and fy > 0 and all(map(math.isfinite, (fx, fy, cx, cy)))):
        raise argparse.ArgumentTypeError(f"--K needs positive finite focal lengths, got {text!r}")
    return intrinsics(fx, fy, cx, cy)


def add_engine_flags(parser: argparse.ArgumentParser) -> None:
    """``--engine``, ``--workers``, ``--address``, ``--retries`` of the per-frame commands
    (``dtof render``, ``dtof simulate``, ``dtof import``; library: :mod:`farm`)."""
    parser.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local: this machine, --workers worker processes (default: 1 = this process); "
        "ray: tasks on a Ray cluster (each in its own worker process)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes (local) or concurrent tasks (ray; default: the cluster's CPUs)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster address HOST:PORT (default: start a local Ray cluster and shut it down)",
    )
    parser.add_argument(
        "--retries",
        type=non_negative_int,
        default=2,
        help="extra attempts of a frame whose task failed or was lost before it is recorded as failed",
    )


def uses_farm(args: argparse.Namespace) -> bool:
    """True when the command must run through :mod:`farm` (more than one worker, or Ray)."""
    return getattr(args, "engine", "local") == "ray" or (getattr(args, "workers", None) or 1) > 1


def run_farm(job, args: argparse.Namespace, command: str) -> int:
    """Run a :class:`farm.Job` with the engine flags; exit status 0 ok, 1 failed frames, 2 the
    engine cannot run (the message says why)."""
    import sys

    from farm import EngineError, run_job

    try:
        counts = run_job(
            job, engine=args.engine, workers=args.workers, address=args.address, retries=args.retries
        )
    except EngineError as exc:
        print(f"dtof {command}: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{command}: {counts['ok']} ok, {counts['failed']} failed, {counts['skipped']} already done "
        f"({args.engine}, {counts['workers']} worker(s), {counts['retried']} retried, "
        f"{counts['seconds']:.1f} s)",
        file=sys.stderr,
    )
    return 1 if counts["failed"] else 0
