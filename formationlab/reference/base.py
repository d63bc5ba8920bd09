"""Path primitives: the base class, their declared parameters and the registry of kinds.

A path primitive is a frozen dataclass subclassing :class:`Primitive`. Its ``kind`` is its name
in scenario files, its fields are its parameters, each declared with :func:`parameter` (unit,
meaning, default, bounds) so that :func:`primitive_parameters` can list them for the scenario
schema (:mod:`formationlab.reference.schema`) and the documentation. :func:`register_primitive`
adds a class to :data:`PRIMITIVES`, which :func:`make_primitive` (hence every scenario file)
looks kinds up in; the built-ins of :mod:`formationlab.reference.primitives` register
themselves when the package is imported.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar, TypeVar

from formationlab.errors import ConfigError
from formationlab.reference.phases import Limits, Phase, Pose
from formationlab.registry import Registry

__all__ = [
    "PRIMITIVES",
    "Parameter",
    "Primitive",
    "make_primitive",
    "parameter",
    "primitive_kinds",
    "primitive_parameters",
    "register_primitive",
]

# Key of a dataclass field's metadata holding its declaration.
_DECLARED = "formationlab.parameter"
# Bounds a parameter may declare (the pydantic / JSON Schema constraint names).
_BOUNDS = ("gt", "ge", "lt", "le", "min_length")


@dataclass(frozen=True)
class Parameter:
    """One parameter of a path primitive, as declared with :func:`parameter`.

    Parameters
    ----------
    name : str
        The key in scenario files (the dataclass field's name).
    unit : str
        SI unit (``"m"``, ``"s"``, ``"°"``), empty for a pure number.
    meaning : str
        One line for the documentation.
    default : object
        The default value, or :data:`dataclasses.MISSING` for a required parameter.
    annotation : object
        The type a scenario value must have (``float``, ``list[tuple[float, float]]``).
    bounds : mapping of str to float
        Constraints named as in pydantic (``gt``, ``ge``, ``lt``, ``le``, ``min_length``). They
        document what the primitive's own validation accepts; the primitive enforces them.

    Examples
    --------
    >>> [(p.name, p.unit, p.required) for p in primitive_parameters("turn_left")]
    [('radius', 'm', True), ('angle_deg', '°', False)]
    >>> primitive_parameters("turn_left")[1].bounds
    {'gt': 0, 'le': 360}
    """

    name: str
    unit: str
    meaning: str
    default: Any
    annotation: Any
    bounds: Mapping[str, float | int]

    @property
    def required(self) -> bool:
        """Whether a scenario must give a value."""
        return self.default is dataclasses.MISSING


@dataclass(frozen=True)
class _Declaration:
    unit: str
    meaning: str
    annotation: Any
    bounds: Mapping[str, float | int]


def parameter(
    unit: str,
    meaning: str,
    default: Any = dataclasses.MISSING,
    *,
    annotation: Any = None,
    **bounds: float | int,
) -> Any:
    """Declare a field of a :class:`Primitive` as a documented parameter.

    Parameters
    ----------
    unit : str
        SI unit of the value (``"m"``, ``"s"``, ``"°"``), ``""`` for none.
    meaning : str
        One line for the documentation.
    default : object, optional
        Default value; without one the parameter is required.
    annotation : object, optional
        Type shown in the schema, if not the field's own annotation.
    **bounds : float
        ``gt``, ``ge``, ``lt``, ``le`` or ``min_length``: the values the primitive accepts.

    Returns
    -------
    dataclasses.Field
        To be assigned to the dataclass field.

    Examples
    --------
    >>> @dataclass(frozen=True)
    ... class Hold:
    ...     duration: float = parameter("s", "time held", 1.0, gt=0)
    >>> primitive_parameters(Hold)
    (Parameter(name='duration', unit='s', meaning='time held', default=1.0, \
annotation=<class 'float'>, bounds={'gt': 0}),)
    """
    unknown = sorted(set(bounds) - set(_BOUNDS))
    if unknown:
        raise TypeError(f"parameter(): unknown bounds {unknown}, expected some of {_BOUNDS}")
    declared = _Declaration(unit, meaning, annotation, dict(bounds))
    return dataclasses.field(default=default, metadata={_DECLARED: declared})


@dataclass(frozen=True)
class Primitive(ABC):
    """A piece of a :class:`~formationlab.reference.PathMotion`, placed where the previous ended.

    Subclasses are frozen dataclasses validated on construction; a bad value raises
    :class:`~formationlab.errors.ConfigError` naming ``ClassName.field`` (or, through
    :class:`~formationlab.reference.PathMotion` / :func:`make_primitive`,
    ``motion[i].field``). A subclass sets ``kind`` (its name in scenario files), declares every
    field with :func:`parameter`, validates them in ``__post_init__`` and implements
    :meth:`phases`; :func:`register_primitive` then makes it available to scenario files.

    Examples
    --------
    A step sideways, the heading kept (a positive offset is to the left):

    >>> import math
    >>> from formationlab.reference import PathMotion, Piece, travel
    >>> @dataclass(frozen=True)
    ... class Sidestep(Primitive):
    ...     kind: ClassVar[str] = "sidestep"
    ...     offset: float = parameter("m", "distance to the left (negative: right)")
    ...
    ...     def phases(self, pose, limits, field):
    ...         x, y, psi = pose
    ...         side = psi + math.copysign(math.pi / 2, self.offset)
    ...         return [travel([Piece(abs(self.offset), x, y, side)], limits, heading=psi)]
    >>> [round(v, 9) + 0.0 for v in PathMotion([Sidestep(-2.0)]).final_pose()]
    [0.0, -2.0, 0.0]
    """

    kind: ClassVar[str]

    @abstractmethod
    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        """The phases this primitive is made of when it starts at ``pose``.

        Parameters
        ----------
        pose : (float, float, float)
            Where the previous primitive ended: ``x, y`` (m) and heading (rad).
        limits : Limits
            Speed and acceleration limits of the path.
        field : str
            Path of this primitive in error messages (``"motion.path[2]"``), for errors that
            depend on the start pose.

        Returns
        -------
        list of Phase
            At least one, each starting where the previous one ends.
        """

    def _name(self, attribute: str) -> str:
        return f"{type(self).__name__}.{attribute}"

    def _set(self, attribute: str, value: Any) -> None:
        object.__setattr__(self, attribute, value)


#: Every path primitive class under its ``kind``; see :func:`register_primitive`.
PRIMITIVES: Registry[type[Primitive]] = Registry("path primitive", field="motion.path[k].kind")

P = TypeVar("P", bound=Primitive)


def primitive_parameters(kind: str | type[Primitive]) -> tuple[Parameter, ...]:
    """The declared parameters of a primitive, in field order.

    Parameters
    ----------
    kind : str or type
        A registered kind (``"forward"``) or a primitive class.

    Returns
    -------
    tuple of Parameter

    Raises
    ------
    UnknownNameError
        For an unknown kind.
    TypeError
        If a field of the class was not declared with :func:`parameter`.

    Examples
    --------
    >>> [(p.name, p.unit, p.default) for p in primitive_parameters("waypoints")][1]
    ('corner_length', 'm', 1.0)
    """
    cls = PRIMITIVES.get(kind) if isinstance(kind, str) else kind
    out = []
    for f in fields(cls):
        declared = f.metadata.get(_DECLARED)
        if declared is None:
            raise TypeError(
                f"{cls.__name__}.{f.name}: declare every field of a path primitive with "
                "parameter(unit, meaning, …)"
            )
        annotation = declared.annotation
        if annotation is None:
            annotation = _field_type(cls, f.name)
        out.append(
            Parameter(f.name, declared.unit, declared.meaning, f.default, annotation,
                      dict(declared.bounds))
        )  # fmt: skip
    return tuple(out)


def _field_type(cls: type, name: str) -> Any:
    try:
        return typing.get_type_hints(cls)[name]
    except NameError as error:
        raise TypeError(
            f"{cls.__name__}.{name}: cannot resolve its annotation ({error}); pass "
            "parameter(…, annotation=<type>)"
        ) from None


def register_primitive(cls: type[P]) -> type[P]:
    """Add a primitive class to :data:`PRIMITIVES` under its ``kind``.

    Usable as a class decorator (above ``@dataclass``). Afterwards scenario files can use the
    kind in ``motion.path``, and the schema and the generated documentation list it.

    Parameters
    ----------
    cls : type
        A concrete frozen dataclass subclassing :class:`Primitive`, with a ``kind`` and every
        field declared with :func:`parameter`.

    Returns
    -------
    type
        ``cls``, unchanged.

    Raises
    ------
    DuplicateNameError
        If the kind is already registered.
    TypeError
        If ``cls`` is not such a class.

    Examples
    --------
    >>> register_primitive(PRIMITIVES.get("forward"))
    Traceback (most recent call last):
    ...
    formationlab.errors.DuplicateNameError: path primitive 'forward' is already registered
    """
    if not (isinstance(cls, type) and issubclass(cls, Primitive) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"{cls!r}: a path primitive is a dataclass subclassing Primitive")
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind.isidentifier():
        raise TypeError(f"{cls.__name__}: set kind = '<name>' (an identifier), got {kind!r}")
    if inspect.isabstract(cls):
        raise TypeError(f"{cls.__name__}: implement phases(pose, limits, field)")
    if any(p.name == "kind" for p in primitive_parameters(cls)):
        raise TypeError(f"{cls.__name__}: 'kind' is reserved, it names the primitive")
    return PRIMITIVES.register(kind, cls)


def primitive_kinds() -> Registry[type[Primitive]]:
    """The registry of path primitive classes under their scenario names: :data:`PRIMITIVES`.

    Returns
    -------
    Registry
        ``forward``, ``backward``, ``turn_left``, ``turn_right``, ``waypoints``, ``wait`` and
        whatever :func:`register_primitive` added.

    Examples
    --------
    >>> primitive_kinds().get("turn_left")
    <class 'formationlab.reference.primitives.TurnLeft'>
    """
    return PRIMITIVES


def make_primitive(spec: Primitive | Mapping[str, Any], field: str = "motion[1]") -> Primitive:
    """Build a primitive from a mapping such as ``{"kind": "forward", "distance": 24}``.

    Parameters
    ----------
    spec : Primitive or mapping
        A primitive (returned as is) or a mapping with a ``kind`` key (see
        :func:`primitive_kinds`) and the primitive's parameters.
    field : str, default "motion[1]"
        Path of ``spec`` used in error messages.

    Returns
    -------
    Primitive

    Raises
    ------
    ConfigError
        Naming ``field.kind`` or ``field.<parameter>``.

    Examples
    --------
    >>> make_primitive({"kind": "turn_right", "radius": 5})
    TurnRight(radius=5.0, angle_deg=90.0)
    >>> make_primitive({"kind": "forward", "distance": -2}, "motion[2]")
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: motion[2].distance: got -2, expected a finite distance > 0 m
    """
    if isinstance(spec, Primitive):
        return spec
    if not isinstance(spec, Mapping):
        raise ConfigError(field, spec, "a motion primitive or a mapping with a 'kind' key")
    params = dict(spec)
    kind = params.pop("kind", None)
    cls = primitive_kinds().get(kind, field=f"{field}.kind")
    names = [f.name for f in fields(cls)]
    for key in params:
        if key not in names:
            raise ConfigError(
                f"{field}.{key}", params[key], f"a parameter of {kind}: {', '.join(names)}"
            )
    for f in fields(cls):
        if f.name not in params and f.default is f.default_factory:  # no default at all
            raise ConfigError(f"{field}.{f.name}", None, f"a value (required by {kind})")
    try:
        return cls(**params)
    except ConfigError as error:
        raise _reprefixed(error, cls.__name__, field) from None


def _reprefixed(error: ConfigError, old: str, new: str) -> ConfigError:
    name = error.field
    if name.startswith(old):
        name = new + name[len(old) :]
    return ConfigError(name, error.value, error.expected, error.hint)
