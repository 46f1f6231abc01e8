"""The controller contract as data, and the check of a controller FMU against it.

The contract (docs/interfaces.md, "Controller FMUs") is the interface every
controller FMU of a system must have, ours and a vendor's: :data:`VARIABLES`
lists each variable with causality, type, unit, variability and the contract
version that introduced it; :data:`CHANGELOG` says what each version changed.

    problems = check_contract("vendor.fmu")          # [] when the FMU may be run
    params, notes = controller_parameters("vendor.fmu", {"machine": "backhoe_crowd"})

:func:`check_contract` names every offending variable with both sides
(declared vs contract) in one :class:`Problem` per offence:

* a file that is not an FMU (not a zip archive, no modelDescription.xml,
  malformed XML), an FMI 1.0 or 3.0 FMU, a model-exchange-only FMU, an FMU
  without a binary for this platform: one problem, nothing else is checked;
* a missing variable (each one, with the version that added it; an FMU of an
  older contract also gets one line pointing at the change log), a wrong
  causality, type, variability or unit (FMI 2.0: the variable's ``unit``, else
  its declaredType's; another name for the same unit is accepted when its
  UnitDefinitions entry has the contract unit's SI base units with factor 1 and
  offset 0), an input that is not in the contract (the master never sets it).

Decisions (docs/interfaces.md):

* **Older contracts are refused**, not run with defaults: an FMU without
  ``fault`` cannot show the master its safe reaction, one without ``p_r_cmd``
  would leave the return line on the plain check valve that makes LSRE
  impossible - a default would silently compare a different machine.
* **Contract parameters are optional** for a vendor FMU (``sample_time``,
  ``machine``): :func:`controller_parameters` keeps the values of those the FMU
  declares and gives a note for each one it lacks; a tuning parameter that is
  asked for (``--param``) but not declared is an InputError listing the FMU's
  parameters.
* Extra outputs (diagnostics) are allowed; extra inputs are not.
* Accepted variabilities: inputs continuous or discrete, Real outputs discrete
  (held between samples) or continuous, Integer outputs discrete, parameters
  fixed or tunable.

A missing file raises :class:`~cosim.errors.MissingFMUError` (exit 3); every
other defect of the file is a problem (a :class:`~cosim.errors.ContractError`,
exit 4, when a run is attempted: :func:`vendor_controller`).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import ContractError, InputError, MissingFMUError

__all__ = ["CONTRACT_VERSION", "CHANGELOG", "ContractVariable", "VARIABLES", "PARAMETERS", "Problem",
           "check_contract", "controller_parameters", "vendor_controller", "describe_problems", "inspect_fmu",
           "CHANGELOG_POINTER"]

#: the version of the contract this master requires
CONTRACT_VERSION = 2

#: where a vendor reads what changed between versions
CHANGELOG_POINTER = "docs/interfaces.md, section 'Controller FMUs', 'Changes'"

#: what each contract version changed (the same text, longer, in docs/interfaces.md)
CHANGELOG: dict[int, str] = {
    0: "draft interface of ../shared/design/ARCHITECTURE.md: inputs v_cmd, p_a, p_b, p_s, p_r, x, v; outputs "
       "i_sa, i_sb, i_at, i_bt, p_s_cmd, mode; parameter sample_time (geometry as loose parameters)",
    1: "output fault added (the safe reaction to a bad measurement must be visible to the master and CI); "
       "the geometry parameters replaced by one String parameter machine",
    2: "output p_r_cmd added (return-line pressure request: the low-side regenerative modes need a return "
       "pressure above the 0.7 MPa check valve, thesis 2.5 eq 2.44-2.46)",
}


@dataclass(frozen=True)
class ContractVariable:
    """One variable of the contract."""

    name: str
    causality: str  #: "input" | "output" | "parameter"
    type: str  #: FMI 2.0 type: "Real" | "Integer" | "String"
    unit: str | None  #: SI unit of a Real (None: no unit)
    variability: str  #: what our controller FMUs declare
    accepted: tuple[str, ...]  #: variabilities a vendor FMU may declare
    since: int  #: contract version that introduced it
    meaning: str = ""
    optional: bool = False  #: a vendor FMU may leave it out (contract parameters only)
    absent: str = ""  #: what happens without it (optional variables)


def _in(name, unit, meaning, since=0):
    return ContractVariable(name, "input", "Real", unit, "continuous", ("continuous", "discrete"), since, meaning)


def _out(name, unit, meaning, since=0, typ="Real"):
    acc = ("discrete", "continuous") if typ == "Real" else ("discrete",)
    return ContractVariable(name, "output", typ, unit, "discrete", acc, since, meaning)


#: the contract, version 2 (docs/interfaces.md), in the order of the doc's table
VARIABLES: tuple[ContractVariable, ...] = (
    _in("v_cmd", "m/s", "commanded piston velocity (operator joystick), + = extension"),
    _in("p_a", "Pa", "head chamber pressure (gauge)"),
    _in("p_b", "Pa", "rod chamber pressure (gauge)"),
    _in("p_s", "Pa", "supply pressure at the valve block (gauge)"),
    _in("p_r", "Pa", "return line pressure (gauge)"),
    _in("x", "m", "piston position (0 = retracted)"),
    _in("v", "m/s", "piston velocity, + = extension"),
    _out("i_sa", "A", "solenoid current of K_sa"),
    _out("i_sb", "A", "solenoid current of K_sb"),
    _out("i_at", "A", "solenoid current of K_at"),
    _out("i_bt", "A", "solenoid current of K_bt"),
    _out("p_s_cmd", "Pa", "pump pressure request"),
    _out("p_r_cmd", "Pa", "return-line pressure request", since=2),
    _out("mode", None, "0 off, 1 PE, 2 PR, 3 HSRE, 4 LSRE, 5 LSRR, 6 PHSRE, 7 PLSRR, 8 PLSRE, 9 spool",
         typ="Integer"),
    _out("fault", None, "0 normal, 1 bad measurement: safe output", since=1, typ="Integer"),
    ContractVariable("sample_time", "parameter", "Real", "s", "fixed", ("fixed", "tunable"), 0,
                     "controller sample period (default 0.01)", optional=True,
                     absent="the FMU samples at its own period"),
    ContractVariable("machine", "parameter", "String", None, "fixed", ("fixed", "tunable"), 1,
                     "machine file (name in models/machines or path)", optional=True,
                     absent="the FMU is not told the machine; it must be made for the scenario's machine"),
)
_BY_NAME = {v.name: v for v in VARIABLES}
#: the contract parameters (optional for a vendor FMU)
PARAMETERS: tuple[str, ...] = tuple(v.name for v in VARIABLES if v.causality == "parameter")

#: SI base-unit exponents of the contract units (to accept another name for the same unit)
_SI = {"m/s": {"m": 1, "s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2}, "m": {"m": 1}, "A": {"A": 1},
       "s": {"s": 1}}
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Problem:
    """One reason to refuse a controller FMU: ``code`` (machine-readable), the ``variable`` it is
    about ("" for the FMU as a whole), and a ``message`` with both sides."""

    code: str
    variable: str
    message: str

    def __str__(self) -> str:
        return f"{self.variable}: {self.message}" if self.variable else self.message


def describe_problems(fmu, problems) -> str:
    """One line: the file, then every problem."""
    return (f"{fmu}: refused by the controller contract v{CONTRACT_VERSION} ({len(problems)} problem"
            f"{'s' if len(problems) != 1 else ''}): " + "; ".join(str(p) for p in problems))


# ----------------------------------------------------------------------------- reading the FMU
def inspect_fmu(fmu_path):
    """(fmpy model description or None, archive names, fatal problems) of a file: the problems that
    end every other check (not an FMU, FMI version, kind, no binary); MissingFMUError if absent."""
    path = Path(fmu_path)
    if not path.exists():
        from cosim.execution import retired_hint

        raise MissingFMUError(f"{path}: controller FMU not found (no such file){retired_hint([path])}")
    if path.is_dir():
        return None, set(), [Problem("not-fmu", "", "a directory, not an FMU (an .fmu file is a zip archive)")]
    from cosim.system.archive import check_archive, refuse_doctype

    try:
        with zipfile.ZipFile(path) as zf:
            try:
                check_archive(zf, "archive")
            except ValueError as exc:  # absolute paths, '..', links, a zip bomb
                return None, set(), [Problem("unsafe-archive", "", f"not an FMU to load: {exc}")]
            names = set(zf.namelist())
            xml = zf.read("modelDescription.xml") if "modelDescription.xml" in names else None
            if xml is not None:
                try:
                    refuse_doctype(xml, "modelDescription.xml")
                except ValueError as exc:
                    return None, names, [Problem("unsafe-xml", "", f"not an FMU to load: {exc}")]
    except zipfile.BadZipFile:
        return None, set(), [Problem("not-fmu", "", "not an FMU: not a zip archive (an FMU is a zip with "
                                                    "modelDescription.xml and binaries/)")]
    except OSError as exc:
        raise MissingFMUError(f"{path}: cannot be read: {exc}") from None
    if xml is None:
        nested = sorted(n for n in names if n.endswith("/modelDescription.xml"))
        hint = f" (found {nested[0]}: zip the FMU's contents, not its folder)" if nested else ""
        return None, names, [Problem("not-fmu", "", f"not an FMU: the zip archive has no modelDescription.xml "
                                                    f"at its top level{hint}")]
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        return None, names, [Problem("not-fmu", "", f"not an FMU: modelDescription.xml is not well-formed XML "
                                                    f"({exc})")]
    if root.tag != "fmiModelDescription":
        return None, names, [Problem("not-fmu", "", f"not an FMU: modelDescription.xml has root <{root.tag}>, "
                                                    f"not <fmiModelDescription>")]
    version = root.get("fmiVersion")
    if version != "2.0":
        what = "an FMU without fmiVersion" if version is None else f"an FMI {version} FMU"
        return None, names, [Problem("fmi-version", "", f"refused: {what}; the controller contract is for FMI 2.0 "
                                                        f"co-simulation FMUs (export the controller as FMI 2.0 "
                                                        f"co-simulation)")]
    if root.find("CoSimulation") is None:
        what = ("a model-exchange-only FMU (no <CoSimulation>)" if root.find("ModelExchange") is not None
                else "an FMU with neither <CoSimulation> nor <ModelExchange>")
        return None, names, [Problem("fmu-kind", "", f"refused: {what}; the controller contract is for FMI 2.0 "
                                                     f"co-simulation FMUs (export it as co-simulation)")]
    try:
        from fmpy import read_model_description

        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - fmpy raises many kinds for a bad description
        return None, names, [Problem("model-description", "", f"modelDescription.xml cannot be read: {exc}")]
    import fmpy

    lib = f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if lib not in names:
        return md, names, [Problem("binary", "", f"no binary for this platform: {lib} is not in the archive")]
    return md, names, []


def _declared_unit(v):
    u = getattr(v, "unit", None)
    if u is None and getattr(v, "declaredType", None) is not None:
        u = getattr(v.declaredType, "unit", None)
    return u


def _dims_text(dims: dict) -> str:
    return ".".join(f"{k}{'' if e == 1 else e}" for k, e in dims.items()) or "1"


def _unit_problem(cv: ContractVariable, v, md) -> str | None:
    if cv.unit is None or v.type != cv.type:
        return None  # no unit in the contract; a type mismatch is reported as such
    declared = _declared_unit(v)
    if declared == cv.unit:
        return None
    detail = ""
    unit = next((u for u in md.unitDefinitions if u.name == declared), None) if declared else None
    bu = getattr(unit, "baseUnit", None)
    if bu is not None:
        dims = {k: int(getattr(bu, k) or 0) for k in _BASE if getattr(bu, k, 0)}
        factor, offset = float(bu.factor or 1.0), float(bu.offset or 0.0)
        if dims == _SI[cv.unit]:
            if factor == 1.0 and offset == 0.0:
                return None  # another name of the same SI unit
            detail = f" (1 {declared} = {factor:g} {cv.unit}{f' + {offset:g}' if offset else ''})"
        else:
            detail = f" (SI base units {_dims_text(dims)}, the contract's {_dims_text(_SI[cv.unit])})"
    shown = repr(declared) if declared else "none"
    return f"unit: declared {shown}{detail}, contract {cv.unit!r} (values at the FMU boundary are SI)"


def _check_variable(cv: ContractVariable, v, md) -> list[Problem]:
    out = []
    if v.causality != cv.causality:
        out.append(Problem("causality", cv.name, f"causality: declared {v.causality!r}, contract "
                                                 f"{cv.causality!r}"))
    if v.type != cv.type:
        out.append(Problem("type", cv.name, f"type: declared {v.type}, contract {cv.type}"))
    if v.variability not in cv.accepted:
        acc = f" (accepted: {', '.join(cv.accepted)})" if len(cv.accepted) > 1 else ""
        out.append(Problem("variability", cv.name, f"variability: declared {v.variability!r}, contract "
                                                   f"{cv.variability!r}{acc}"))
    unit = _unit_problem(cv, v, md)
    if unit:
        out.append(Problem("unit", cv.name, unit))
    return out


def _signature(cv: ContractVariable) -> str:
    return f"{cv.causality} {cv.type}" + (f" [{cv.unit}]" if cv.unit else "")


def check_contract(fmu_path) -> list[Problem]:
    """Every reason to refuse ``fmu_path`` as a controller (empty: it may be run).

    Raises MissingFMUError only when there is no such file.
    """
    md, _, fatal = inspect_fmu(fmu_path)
    if fatal:
        return fatal
    declared = {v.name: v for v in md.modelVariables}
    problems: list[Problem] = []
    missing: list[ContractVariable] = []
    for cv in VARIABLES:
        v = declared.get(cv.name)
        if v is None:
            if not cv.optional:
                missing.append(cv)
                problems.append(Problem("missing", cv.name, f"missing: the contract's {_signature(cv)} "
                                                            f"({cv.meaning}), added in contract v{cv.since}"))
            continue
        problems += _check_variable(cv, v, md)
    if missing:
        # the newest version whose variables are all there: an FMU of an older contract gets the pointer
        have = max((k for k in CHANGELOG if all(cv.since > k for cv in missing)), default=-1)
        if have >= 0:
            lacks = ", ".join(f"{cv.name} (added in v{cv.since})" for cv in sorted(missing, key=lambda c: c.since))
            problems.append(Problem(
                "old-contract", "",
                f"the FMU has the interface of an older controller contract: it lacks {lacks}; older contracts are "
                f"refused, not run with defaults; what changed and why: {CHANGELOG_POINTER}"))
    for v in md.modelVariables:
        if v.causality == "input" and v.name not in _BY_NAME:
            problems.append(Problem("unexpected-input", v.name, f"input not in the contract ({v.type}): the "
                                                                f"master never sets it"))
    return problems


def controller_parameters(fmu_path, wanted: dict) -> tuple[dict, list[str]]:
    """The parameter values to set on a vendor controller FMU, and notes (one line each).

    ``wanted``: the contract parameters the system would set (``machine``,
    ``sample_time``) and tuning parameters asked for.  A contract parameter the
    FMU does not declare is left out with a note; a tuning parameter it does
    not declare is an InputError that lists the FMU's parameters.
    """
    md, _, fatal = inspect_fmu(fmu_path)
    if md is None:
        raise ContractError(describe_problems(fmu_path, fatal), fatal, fmu_path)
    declared = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    params: dict = {}
    notes: list[str] = []
    for name in PARAMETERS:
        cv = _BY_NAME[name]
        if name in declared:
            if name in wanted:
                params[name] = wanted[name]
        else:
            given = f" ({name} = {wanted[name]!r} not set)" if name in wanted else ""
            notes.append(f"{fmu_path}: no contract parameter {name!r} (optional): {cv.absent}{given}")
    unknown = [k for k in wanted if k not in PARAMETERS and k not in declared]
    if unknown:
        raise InputError(f"{fmu_path}: the FMU has no parameter {', '.join(repr(k) for k in unknown)}; its "
                         f"parameters: {', '.join(sorted(declared)) or 'none'}")
    params.update({k: val for k, val in wanted.items() if k not in PARAMETERS})
    return params, notes


def vendor_controller(fmu_path, wanted: dict) -> tuple[dict, list[str]]:
    """Check ``fmu_path`` against the contract (ContractError listing every problem) and return
    :func:`controller_parameters` ``(params, notes)``: what runs do before a vendor controller."""
    problems = check_contract(fmu_path)
    if problems:
        raise ContractError(describe_problems(fmu_path, problems), problems, fmu_path)
    return controller_parameters(fmu_path, wanted)
