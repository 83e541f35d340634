"""The rig's parameters: load from ``config/rig.yaml``, convert to SI, validate.

Pure module (no rclpy). :class:`RigParameters` — the physical parameters of the paper's Tables
1 and 2 plus the documented choices (``docs/parameters.md``), all in SI, with
:func:`load_rig_parameters` reading the YAML file of paper-unit entries and
:func:`rig_from_paper_units` doing the conversion and validation. The checks of a configuration
value (``ParameterError``, ``check_number``, ``ParamSpec``) are :mod:`mmam_common.rig.validation`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from mmam_common.rig.units import to_si
from mmam_common.rig.validation import ParameterError, check_number

__all__ = [
    "AMPLIFIERS",
    "RigParameters",
    "default_config_dir",
    "default_rig_file",
    "cached_rig_parameters",
    "load_rig_document",
    "load_rig_parameters",
    "rig_from_paper_units",
]


# Which YAML section and key each SI field comes from, and the sign constraint it obeys.
# "pos": > 0, "nonneg": >= 0, "ratio": 0 <= x < 1.
_FIELDS: dict[str, tuple[str, str, str]] = {
    # field name: (section, key, constraint)
    "R1": ("table1", "R1", "pos"),
    "Ke1": ("table1", "Ke1", "pos"),
    "Kt1": ("table1", "Kt1", "pos"),
    "K1": ("table1", "K1", "pos"),
    "B1": ("table1", "B1", "nonneg"),
    "m_c": ("table1", "m_c", "pos"),
    "L": ("table1", "L", "pos"),
    "m": ("table1", "m", "pos"),
    "M": ("table1", "M", "nonneg"),
    "R2": ("table2", "R2", "pos"),
    "Ke2": ("table2", "Ke2", "pos"),
    "Kt2": ("table2", "Kt2", "pos"),
    "r": ("table2", "r", "pos"),
    "I": ("table2", "I", "pos"),
    "E": ("table2", "E", "pos"),
    "N": ("table2", "N", "pos"),
    "J": ("table2", "J", "pos"),
    "B2": ("choices", "B2", "nonneg"),
    "modal_damping": ("choices", "modal_damping", "ratio"),
    "stroke_limit": ("choices", "stroke_limit", "pos"),
    "amp_limit_coil": ("choices", "amp_limit_coil", "pos"),
    "amp_limit_base": ("choices", "amp_limit_base", "pos"),
    "coulomb_friction": ("choices", "coulomb_friction", "nonneg"),
    "stiction": ("choices", "stiction", "nonneg"),
    "backlash": ("choices", "backlash", "nonneg"),
    "dead_zone": ("choices", "dead_zone", "nonneg"),
}


AMPLIFIERS = ("voltage", "current")
"""The amplifier kinds a rig file may name (``choices.amplifier``, docs/model.md "Amplifiers")."""


# Optional entries: (section, key, constraint); missing -> the documented default (None for
# the numbers: the stall assumption, see RigParameters).
_OPTIONAL_FIELDS: dict[str, tuple[str, str, str]] = {
    "amplifier": ("choices", "amplifier", "amplifier"),
    "coil_transconductance": ("choices", "coil_transconductance", "pos"),
    "base_transconductance": ("choices", "base_transconductance", "pos"),
    "coil_current_limit": ("choices", "coil_current_limit", "pos"),
    "base_current_limit": ("choices", "base_current_limit", "pos"),
}


@dataclasses.dataclass(frozen=True)
class RigParameters:
    """Physical parameters of the rig, all SI.

    Attributes
    ----------
    R1 : float
        Coil resistance [ohm] (Table 1).
    Ke1 : float
        Coil back-EMF constant [V/(m/s)] (Table 1).
    Kt1 : float
        Coil force constant [N/A] (Table 1).
    K1 : float
        Flexure spring constant [N/m] (Table 1).
    B1 : float
        Flexure damping constant [N/(m/s)] (Table 1).
    m_c : float
        Proof-mass mass [kg] (Table 1).
    L : float
        Beam length [m] (Table 1).
    m : float
        Beam mass per unit length [kg/m] (Table 1).
    M : float
        Concentrated tip mass, without the proof mass [kg] (Table 1).
    R2 : float
        Base motor armature resistance [ohm] (Table 2).
    Ke2 : float
        Base motor back-EMF constant [V/(rad/s)] (Table 2).
    Kt2 : float
        Base motor torque constant [N*m/A] (Table 2).
    r : float
        Chain sprocket radius [m] (Table 2).
    I : float
        Beam cross-section area moment of inertia [m^4] (Table 2).
    E : float
        Young's modulus [Pa] (Table 2).
    N : float
        Overall reduction ratio motor -> sprocket [-] (Table 2).
    J : float
        Moment of inertia on the motor axis, slide carriage and drive included, beam and
        actuator excluded [kg*m^2] (Table 2).
    B2 : float
        Viscous friction on the motor axis [N*m/(rad/s)] (missing from the paper).
    modal_damping : float
        Damping ratio of every beam mode [-] (choice).
    stroke_limit : float
        Proof-mass end stop, +/- [m] (Section 6.2).
    amp_limit_coil, amp_limit_base : float
        Amplifier saturation, +/- [V].
    coulomb_friction, stiction : float
        Slide Coulomb (sliding) and breakaway friction force [N].
    backlash : float
        Total chain-drive play at the slide [m].
    dead_zone : float
        Base amplifier dead zone, +/- [V].
    amplifier : {"voltage", "current"}
        The power amplifiers of both motors (docs/model.md "Amplifiers"). ``voltage`` (Fig. 3,
        Eqs. 9-12): the command is the motor voltage, clipped at ``amp_limit_*``, and the back
        EMF through R damps the motion. ``current`` (Section 2, l.36, "current-controlled"):
        the command sets the current ``G u``, clipped at the current limit; the current loop
        cancels the back EMF, so its damping is gone.
    coil_transconductance, base_transconductance : float or None
        Current amplifier gain G [A/V]. None: ``1 / R`` (the stall current of a volt through
        R: the same force per volt at rest as the voltage amplifier). Tables 1-2 give none.
    coil_current_limit, base_current_limit : float or None
        Current amplifier limit [A]. None: ``amp_limit / R`` (the current the +/-10 V drives
        through R at stall).
    """

    R1: float
    Ke1: float
    Kt1: float
    K1: float
    B1: float
    m_c: float
    L: float
    m: float
    M: float
    R2: float
    Ke2: float
    Kt2: float
    r: float
    I: float  # noqa: E741 (Table 2's symbol for the area moment of inertia)
    E: float
    N: float
    J: float
    B2: float
    modal_damping: float
    stroke_limit: float
    amp_limit_coil: float
    amp_limit_base: float
    coulomb_friction: float
    stiction: float
    backlash: float
    dead_zone: float
    amplifier: str = "voltage"
    coil_transconductance: float | None = None
    base_transconductance: float | None = None
    coil_current_limit: float | None = None
    base_current_limit: float | None = None

    def __post_init__(self) -> None:
        for name, (_section, _key, constraint) in _FIELDS.items():
            _check_constraint(name, getattr(self, name), constraint)
        for name, (_section, _key, constraint) in _OPTIONAL_FIELDS.items():
            if getattr(self, name) is not None:
                _check_constraint(name, getattr(self, name), constraint)
        if self.stiction and self.stiction < self.coulomb_friction:
            raise ParameterError(
                f"stiction: breakaway force {self.stiction} N is below the Coulomb "
                f"friction {self.coulomb_friction} N; it must be >= it (or 0 to disable)"
            )

    @property
    def current_amplifier(self) -> bool:
        """The amplifiers are current-controlled (no back-EMF damping)."""
        return self.amplifier == "current"

    def _amplifier_gain(self, transconductance: float | None, resistance: float) -> float:
        """One amplifier's current per command volt [A/V]: its transconductance (a current
        amplifier that states it), else 1 / ``resistance`` (at stall)."""
        if self.current_amplifier and transconductance is not None:
            return transconductance
        return 1.0 / resistance

    def _command_limit(self, voltage_limit: float, current_limit: float | None, resistance: float,
                       gain: float) -> float:
        """One amplifier's largest command [V]: ``voltage_limit``, or (a current amplifier) its
        current limit (default ``voltage_limit / resistance``) over ``gain``."""
        if not self.current_amplifier:
            return voltage_limit
        limit = current_limit if current_limit is not None else voltage_limit / resistance
        return limit / gain

    @property
    def coil_gain(self) -> float:
        """Coil current per command volt, G1 [A/V] (1/R1 at stall for a voltage amplifier)."""
        return self._amplifier_gain(self.coil_transconductance, self.R1)

    @property
    def base_gain(self) -> float:
        """Base motor current per command volt at stall, G2 [A/V]."""
        return self._amplifier_gain(self.base_transconductance, self.R2)

    @property
    def coil_command_limit(self) -> float:
        """Largest coil command [V]: ``amp_limit_coil``, or the current limit over G1."""
        return self._command_limit(self.amp_limit_coil, self.coil_current_limit, self.R1, self.coil_gain)

    @property
    def base_command_limit(self) -> float:
        """Largest base command [V]: ``amp_limit_base``, or the current limit over G2."""
        return self._command_limit(self.amp_limit_base, self.base_current_limit, self.R2, self.base_gain)

    @property
    def EI(self) -> float:
        """Flexural rigidity E*I [N*m^2]."""
        return self.E * self.I

    @property
    def meters_per_motor_rad(self) -> float:
        """Slide travel per motor radian, r / N [m/rad] (the paper's C2, docs/parameters.md)."""
        return self.r / self.N

    @property
    def slide_equivalent_mass(self) -> float:
        """J reflected to the slide as a translational mass, J (N / r)^2 [kg]."""
        return self.J / self.meters_per_motor_rad**2

    def replace(self, **changes: Any) -> RigParameters:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """All fields as a plain ``{name: SI value}`` dict (``amplifier``: its kind)."""
        return dataclasses.asdict(self)


def _check_constraint(name: str, value: Any, constraint: str) -> None:
    if constraint == "amplifier":
        if value not in AMPLIFIERS:
            raise ParameterError(f"{name}: {value!r} is not one of {', '.join(AMPLIFIERS)}")
        return
    check_number(name, value)
    if constraint == "pos" and not value > 0:
        raise ParameterError(f"{name}: value {value!r} must be > 0")
    if constraint == "nonneg" and not value >= 0:
        raise ParameterError(f"{name}: value {value!r} must be >= 0")
    if constraint == "ratio" and not 0 <= value < 1:
        raise ParameterError(f"{name}: value {value!r} must be in [0, 1)")


def _as_number(name: str, raw: Any) -> float:
    # PyYAML (YAML 1.1) reads "10.5e6" as a string: accept numeric strings, nothing else.
    if isinstance(raw, str):
        try:
            return float(raw)
        except ValueError:
            raise ParameterError(f"{name}: expected a number, got {raw!r}") from None
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ParameterError(f"{name}: expected a number, got {raw!r}")
    return float(raw)


def rig_from_paper_units(document: Mapping[str, Any]) -> RigParameters:
    """Convert a parsed ``rig.yaml`` document (paper units) to :class:`RigParameters` (SI).

    Parameters
    ----------
    document : Mapping
        ``{section: {key: {"value": float, "unit": str, ...}}}`` with sections ``table1``,
        ``table2``, ``choices``.

    Raises
    ------
    ParameterError
        Naming the parameter, if an entry is missing, has no value, an unknown unit, or a
        value that is non-finite or breaks its sign constraint.
    """
    if not isinstance(document, Mapping):
        raise ParameterError(f"rig parameters: expected a mapping, got {type(document).__name__}")
    values: dict[str, float] = {}
    for name, (section, key, _constraint) in _FIELDS.items():
        entries = document.get(section)
        if not isinstance(entries, Mapping) or key not in entries:
            raise ParameterError(f"{name}: missing entry {section}.{key}")
        entry = entries[key]
        if not isinstance(entry, Mapping) or "value" not in entry or "unit" not in entry:
            raise ParameterError(f"{name}: entry {section}.{key} must have 'value' and 'unit'")
        raw = _as_number(name, entry["value"])
        # Sign constraints hold in any unit (all factors are positive): check the value as
        # the user wrote it, so the message shows their number.
        _check_constraint(name, raw, _FIELDS[name][2])
        try:
            values[name] = to_si(raw, str(entry["unit"]))
        except ValueError as exc:
            raise ParameterError(f"{name}: {exc}") from None
    optional: dict[str, Any] = {}
    for name, (section, key, constraint) in _OPTIONAL_FIELDS.items():
        entry = (document.get(section) or {}).get(key)
        if entry is None:
            continue
        if not isinstance(entry, Mapping) or "value" not in entry:
            raise ParameterError(f"{name}: entry {section}.{key} must have 'value'")
        if constraint == "amplifier":
            _check_constraint(name, entry["value"], constraint)
            optional[name] = entry["value"]
            continue
        if "unit" not in entry:
            raise ParameterError(f"{name}: entry {section}.{key} must have 'value' and 'unit'")
        raw = _as_number(name, entry["value"])
        _check_constraint(name, raw, constraint)
        try:
            optional[name] = to_si(raw, str(entry["unit"]))
        except ValueError as exc:
            raise ParameterError(f"{name}: {exc}") from None
    fields: dict[str, Any] = {**values, **optional}
    return RigParameters(**fields)


def default_config_dir() -> Path:
    """The project's ``config/`` folder.

    ``MMAM_CONFIG_DIR`` wins when set (``scripts/env.sh`` sets it); else the installed share
    folder of mmam_common, else the source tree's ``config/``.
    """
    env = os.environ.get("MMAM_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "config" / "rig.yaml"
        if candidate.is_file():
            return candidate.parent
        shared = parent / "share" / "mmam_common" / "config" / "rig.yaml"
        if shared.is_file():
            return shared.parent
    raise ParameterError("config: cannot find config/rig.yaml; set MMAM_CONFIG_DIR")


def default_rig_file() -> Path:
    """``rig.yaml`` inside :func:`default_config_dir`."""
    return default_config_dir() / "rig.yaml"


FAST_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (the same documents, several times faster: the ensemble
reads a rig variant per case), else the pure-Python one."""


def load_rig_document(path: str | os.PathLike[str] | None = None) -> tuple[Any, Path]:
    """Read a rig parameter YAML file; returns ``(parsed document, file)``.

    Raises
    ------
    ParameterError
        If the file cannot be read or parsed, naming the file.
    """
    file = Path(path) if path is not None else default_rig_file()
    return _parse_rig_text(_read_rig_text(file), file), file


def _read_rig_text(file: Path) -> str:
    try:
        return file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"rig parameters: cannot read {file}: {exc.strerror}") from None


def _parse_rig_text(text: str, file: Path) -> Any:
    try:
        try:
            return yaml.load(text, Loader=FAST_SAFE_LOADER)  # noqa: S506 - a safe loader
        except yaml.YAMLError:
            return yaml.safe_load(text)  # the pure-Python parser's own message, below
    except yaml.YAMLError as exc:
        # One line: the parser's own message spans several (context, snippet, caret).
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ParameterError(f"rig parameters: {file} is not valid YAML{where}: {problem}") from None


def load_rig_parameters(path: str | os.PathLike[str] | None = None) -> RigParameters:
    """Read a rig parameter YAML file (paper units) and return SI parameters.

    Parameters
    ----------
    path : path-like, optional
        The file; :func:`default_rig_file` when omitted.

    Raises
    ------
    ParameterError
        If the file cannot be read or parsed, naming the file, or if a value is invalid,
        naming the parameter.
    """
    document, file = load_rig_document(path)
    return _rig_of(document, file)


def _rig_of(document: Any, file: Path) -> RigParameters:
    try:
        return rig_from_paper_units(document)
    except ParameterError as exc:
        raise ParameterError(f"{exc} (in {file})") from None


@functools.lru_cache(maxsize=256)
def _cached_rig(text: str) -> RigParameters:
    # Keyed by the text alone: a sweep writes the same rig variant into more than one folder
    # (its record's and this host's cache), and the file's name only enters an error message,
    # which cached_rig_parameters makes again naming the file (errors are not cached).
    return _rig_of(_parse_rig_text(text, Path("<text>")), Path("<text>"))


def cached_rig_parameters(path: str | os.PathLike[str] | None = None) -> RigParameters:
    """:func:`load_rig_parameters`, parsed once per process for the same file text.

    The file is read every call (microseconds) and the key is its text, so a rewritten file is
    parsed again however fast it was rewritten; parsing is what costs (milliseconds): a sweep
    reads the same rig variants for every design, and its forked workers inherit what the
    parent parsed. The result is a frozen dataclass, shared by the callers. Raises what
    :func:`load_rig_parameters` raises.
    """
    file = Path(path) if path is not None and str(path) != "" else default_rig_file()
    text = _read_rig_text(file)
    try:
        return _cached_rig(text)
    except ParameterError:
        return _rig_of(_parse_rig_text(text, file), file)  # raises, naming the file
