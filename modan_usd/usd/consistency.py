"""The structure consistency checker (paper function 7) on USD stages, built on UsdValidation.

MODAN's checks are registered as UsdValidation validators (keyword
``ModanValidators``) next to USD's own, so any pipeline that imports
``modan_usd`` can run them through ``UsdValidation.ValidationContext``:

=====================================  =====  ==============================================
validator                              kind   checks
=====================================  =====  ==============================================
``modanValidators:StageValidator``     stage  upAxis / metersPerUnit / kilogramsPerUnit, a SkelRoot exists
``modanValidators:SkeletonValidator``  prim   on a SkelRoot: one Skeleton, one joint tree, link prims <-> joints
``modanValidators:SchemaValidator``    prim   on link/character prims: authored attributes, joint type, limit instances
``modanValidators:CharacterValidator`` prim   on a SkelRoot: masses, inertia, limits, rest pose, weights, environment
``modanValidators:SymmetryValidator``  prim   on a SkelRoot: left/right asymmetry (warnings, 5 % tolerance)
=====================================  =====  ==============================================

:func:`check_stage` runs them together with UsdSkel's validators (keyword
``UsdSkelValidators``) and two core ones (composition errors, attribute type
mismatches) and turns every ``UsdValidation.ValidationError`` into an
:class:`Issue`. The codes are listed in ``docs/checker.md``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import replace

from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation

from modan_usd.character.consistency import (
    DEFAULT_ASYMMETRY_TOLERANCE,
    CheckReport,
    Issue,
    check_environment,
    check_link,
    check_symmetry,
)
from modan_usd.character.model import JOINT_TYPES, LIMIT_INSTANCES, Character
from modan_usd.errors import InputError
from modan_usd.usd.character_reader import _link_prims, find_skel_root, read_character
from modan_usd.usd.stage_io import open_stage

__all__ = [
    "MODAN_VALIDATORS", "CheckReport", "Issue", "check_stage", "check_stage_file", "register_validators",
]

VALIDATOR_KEYWORD = "ModanValidators"
STAGE_VALIDATOR = "modanValidators:StageValidator"
SKELETON_VALIDATOR = "modanValidators:SkeletonValidator"
SCHEMA_VALIDATOR = "modanValidators:SchemaValidator"
CHARACTER_VALIDATOR = "modanValidators:CharacterValidator"
SYMMETRY_VALIDATOR = "modanValidators:SymmetryValidator"
MODAN_VALIDATORS: tuple[str, ...] = (
    STAGE_VALIDATOR, SKELETON_VALIDATOR, SCHEMA_VALIDATOR, CHARACTER_VALIDATOR, SYMMETRY_VALIDATOR,
)
USDSKEL_KEYWORD = "UsdSkelValidators"
CORE_VALIDATORS: tuple[str, ...] = ("usdValidation:CompositionErrorTest", "usdValidation:AttributeTypeMismatch")
LINK_API, LIMIT_API, CHARACTER_API = "ModanLinkAPI", "ModanJointLimitAPI", "ModanCharacterAPI"
_SHOWN = 8


def _listed(names: list[str]) -> str:
    return ", ".join(names[:_SHOWN]) + (f", ... ({len(names)} in all)" if len(names) > _SHOWN else "")


def _issue(severity: str, code: str, path: Sdf.Path | str, message: str) -> Issue:
    return Issue(severity, code, str(path), message)  # type: ignore[arg-type]


# ---------------------------------------------------------------- stage metadata


def stage_metadata_issues(stage: Usd.Stage) -> list[Issue]:
    """Up axis, units and the presence of a SkelRoot.

    Missing ``upAxis`` or ``metersPerUnit`` is an error (USD falls back to Y
    and to centimetres, silently changing gravity's direction or the size of
    every bone); missing ``kilogramsPerUnit`` is a warning (MODAN masses are
    in kg whatever it says; only UsdPhysics readers use it).
    """
    issues = []
    where = f"root layer {stage.GetRootLayer().identifier}"
    if not stage.HasAuthoredMetadata("upAxis"):
        issues.append(_issue("error", "stage.missing_up_axis", "/",
                             f"upAxis is not authored on the {where} (readers fall back to "
                             f"{UsdGeom.GetFallbackUpAxis()}); set it to Y or Z"))
    elif str(stage.GetMetadata("upAxis")) not in ("Y", "Z"):
        issues.append(_issue("error", "stage.invalid_up_axis", "/",
                             f"upAxis is '{stage.GetMetadata('upAxis')}'; valid: Y, Z"))
    for key, severity, fallback, hint in (
        ("metersPerUnit", "error", "0.01 (centimetres)", "e.g. 1.0 for metres"),
        ("kilogramsPerUnit", "warning", "1.0", "e.g. 1.0 for kilograms"),
    ):
        snake = "meters_per_unit" if key == "metersPerUnit" else "kilograms_per_unit"
        if not stage.HasAuthoredMetadata(key):
            issues.append(_issue(severity, f"stage.missing_{snake}", "/",
                                 f"{key} is not authored on the {where} (readers fall back to {fallback}); "
                                 f"set it, {hint}"))
            continue
        value = stage.GetMetadata(key)
        if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            issues.append(_issue("error", f"stage.invalid_{snake}", "/", f"{key} is {value}; must be a number > 0"))
    if not any(prim.IsA(UsdSkel.Root) for prim in stage.Traverse()):
        issues.append(_issue("error", "stage.no_skel_root", "/",
                             f"the stage ({stage.GetRootLayer().identifier}) has no SkelRoot prim: it holds no "
                             "UsdSkel character"))
    return issues


# ---------------------------------------------------------------- skeleton and link prims


def _skeleton_prims(root: Usd.Prim) -> list[Usd.Prim]:
    return [p for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)]


def skeleton_structure_issues(root: Usd.Prim) -> list[Issue]:
    """One Skeleton under the SkelRoot whose joints form exactly one tree (via ``UsdSkel.Topology``)."""
    skels = _skeleton_prims(root)
    if not skels:
        return [_issue("error", "skeleton.missing", root.GetPath(),
                       "SkelRoot has no Skeleton prim; MODAN needs one Skeleton under each SkelRoot")]
    issues = []
    skel = skels[0]
    if len(skels) > 1:
        issues.append(_issue("warning", "skeleton.multiple", root.GetPath(),
                             f"SkelRoot has {len(skels)} Skeletons; only the first ({skel.GetPath()}) is used"))
    joints = [str(j) for j in (UsdSkel.Skeleton(skel).GetJointsAttr().Get() or [])]
    if not joints:
        return issues + [_issue("error", "skeleton.no_joints", skel.GetPath(), "Skeleton has no joints")]
    dupes = sorted({j for j in joints if joints.count(j) > 1})
    if dupes:
        return issues + [_issue("error", "skeleton.duplicate_joint", skel.GetPath(),
                                f"joints listed more than once: {_listed(dupes)}; each joint path must be unique")]
    topology = UsdSkel.Topology(joints)
    valid, why = topology.Validate()
    if not valid:
        return issues + [_issue("error", "skeleton.invalid_topology", skel.GetPath(),
                                f"joints do not form a valid tree: {why}; list every parent before its children")]
    roots = [joints[i] for i, parent in enumerate(topology.GetParentIndices()) if parent < 0]
    if len(roots) > 1:
        issues.append(_issue("error", "skeleton.multiple_roots", skel.GetPath(),
                             f"{len(roots)} root joints ({_listed(roots)}); MODAN needs one tree: make every joint "
                             f"but one a descendant of the root in its path"))
    return issues


def _modan_link_prims(root: Usd.Prim) -> list[Usd.Prim]:
    return [p for p in Usd.PrimRange(root) if LINK_API in p.GetAppliedSchemas()]


def _token(prim: Usd.Prim, name: str) -> str:
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    return str(value or "")


def _joint_of(prim: Usd.Prim) -> str:
    return _token(prim, "modan:joint")


def _joint_type_of(prim: Usd.Prim) -> str:
    return _token(prim, "modan:jointType")


def link_mapping_issues(root: Usd.Prim) -> list[Issue]:
    """Every joint has exactly one link prim and every link prim names a joint; the root's joint type."""
    skels = _skeleton_prims(root)
    if not skels:
        return []
    skel = skels[0]
    joints = [str(j) for j in (UsdSkel.Skeleton(skel).GetJointsAttr().Get() or [])]
    if not joints:
        return []
    parents = UsdSkel.Topology(joints).GetParentIndices()
    is_root = {j: parents[i] < 0 for i, j in enumerate(joints)}
    issues = []
    owner: dict[str, Usd.Prim] = {}
    for prim in _modan_link_prims(root):
        joint = _joint_of(prim)
        if joint not in is_root:
            named = f"modan:joint '{joint}' names no joint" if joint else "modan:joint is empty; it must name a joint"
            issues.append(_issue("error", "link.unknown_joint", prim.GetPath(),
                                 f"{named} of {skel.GetPath()}; joints are: {_listed(joints)}"))
        elif joint in owner:
            issues.append(_issue("error", "link.duplicate_joint", prim.GetPath(),
                                 f"joint '{joint}' already has the link prim {owner[joint].GetPath()}; "
                                 "each joint takes exactly one link prim: remove one"))
        else:
            owner[joint] = prim
            joint_type = _joint_type_of(prim)
            if is_root[joint] and joint_type not in ("free", "fixed", ""):
                issues.append(_issue("error", "link.root_joint_type", prim.GetPath(),
                                     f"root joint '{joint}' has jointType '{joint_type}'; valid for the root: "
                                     "free, fixed"))
            elif not is_root[joint] and joint_type == "free":
                issues.append(_issue("error", "link.free_non_root", prim.GetPath(),
                                     f"joint '{joint}' is not the root but has jointType 'free'; valid: "
                                     "spherical, revolute, fixed"))
    links_path = root.GetPath().AppendChild("Links")
    for joint in joints:
        if joint not in owner:
            leaf = joint.rsplit("/", 1)[-1]
            issues.append(_issue("error", "link.missing_prim", skel.GetPath(),
                                 f"missing link prim for joint '{joint}' (expected a {LINK_API} prim such as "
                                 f"{links_path}/{leaf}); run 'modan rig' on this stage"))
    return issues


# ---------------------------------------------------------------- schema attributes


def _schema_attributes(api: str, instance: str = "") -> list[str]:
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)
    names = [str(n) for n in definition.GetPropertyNames()] if definition else []
    if instance:
        names = [Usd.SchemaRegistry.MakeMultipleApplyNameInstance(n, instance) for n in names]
    return sorted(names)


def _missing_attributes(prim: Usd.Prim, names: list[str], api: str) -> list[Issue]:
    issues = []
    for name in names:
        attr = prim.GetAttribute(name)
        if not attr or not attr.HasAuthoredValue():
            fallback = attr.Get() if attr else None
            issues.append(_issue("error", "attribute.missing", prim.GetPath(),
                                 f"{name} ({api}) is not authored (reads the fallback {fallback}); author every "
                                 f"{api} attribute, e.g. re-run 'modan rig'"))
    return issues


def _limit_instances(prim: Usd.Prim) -> list[str]:
    found = []
    for schema in prim.GetAppliedSchemas():
        name, instance = Usd.SchemaRegistry.GetTypeNameAndInstance(schema)
        if name == LIMIT_API:
            found.append(str(instance))
    return found


def schema_issues(prim: Usd.Prim) -> list[Issue]:
    """On a link prim: joint type, limit instances for it, every attribute authored; on a SkelRoot: its API."""
    schemas = prim.GetAppliedSchemas()
    issues = []
    if prim.IsA(UsdSkel.Root) and CHARACTER_API not in schemas:
        issues.append(_issue("warning", "character.missing_api", prim.GetPath(),
                             f"SkelRoot has no {CHARACTER_API}: gravity, friction and solver settings take "
                             "their defaults; run 'modan rig' to author them"))
    if CHARACTER_API in schemas:
        issues += _missing_attributes(prim, _schema_attributes(CHARACTER_API), CHARACTER_API)
    if LINK_API not in schemas:
        return issues
    parent = prim.GetParent()
    while parent and not parent.IsPseudoRoot() and not parent.IsA(UsdSkel.Root):
        parent = parent.GetParent()
    if not parent or parent.IsPseudoRoot():
        issues.append(_issue("error", "link.outside_skel_root", prim.GetPath(),
                             f"{LINK_API} prim is not under a SkelRoot; put link prims under <SkelRoot>/Links"))
    issues += _missing_attributes(prim, _schema_attributes(LINK_API), LINK_API)
    joint_type = _joint_type_of(prim)
    if joint_type not in JOINT_TYPES:
        issues.append(_issue("error", "link.invalid_joint_type", prim.GetPath(),
                             f"jointType '{joint_type}' is not valid; valid: {', '.join(JOINT_TYPES)}"))
        return issues
    applied, expected = _limit_instances(prim), LIMIT_INSTANCES[joint_type]
    missing = [n for n in expected if n not in applied]
    if missing:
        issues.append(_issue("error", "limit.missing_instance", prim.GetPath(),
                             f"a {joint_type} joint needs {LIMIT_API}:{', '.join(expected)}; missing: "
                             f"{', '.join(missing)}"))
    for name in applied:
        if name not in expected:
            valid = ", ".join(expected) if expected else "none"
            issues.append(_issue("error", "limit.unexpected_instance", prim.GetPath(),
                                 f"{LIMIT_API}:{name} does not fit a {joint_type} joint; valid instances: {valid}"))
        else:
            issues += _missing_attributes(prim, _schema_attributes(LIMIT_API, name), f"{LIMIT_API}:{name}")
    return issues


# ---------------------------------------------------------------- character values


def _read_for_checks(root: Usd.Prim) -> tuple[Character | None, dict[str, str], list[Issue]]:
    """The character, link name -> link prim path (rigged links only), and a read failure as an issue.

    Returns no character and no issue when the skeleton structure is broken
    or a link prim has an invalid joint type (the skeleton and schema
    validators report those).
    """
    if any(i.severity == "error" for i in skeleton_structure_issues(root)):
        return None, {}, []
    if any(_joint_type_of(prim) not in JOINT_TYPES for prim in _modan_link_prims(root)):
        return None, {}, []
    try:
        character = read_character(root.GetStage(), str(root.GetPath()), require_links=False, check_values=False)
    except Exception as exc:  # a checker reports what it cannot read instead of crashing
        text = str(exc).strip().splitlines()
        detail = text[-1].strip() if text else type(exc).__name__
        return None, {}, [_issue("error", "character.unreadable", root.GetPath(),
                                 f"the character cannot be read: {detail}")]
    prims = _link_prims(root)
    paths = {link.name: str(prims[link.joint_path].GetPath()) for link in character.links if link.joint_path in prims}
    return character, paths, []


def _located(issues: list[Issue], paths: dict[str, str], root: Usd.Prim) -> list[Issue]:
    return [replace(i, path=paths.get(i.link, str(root.GetPath()))) for i in issues]


def character_issues(root: Usd.Prim) -> list[Issue]:
    """Per-link values of the rigged links and the environment (see :mod:`modan_usd.character.consistency`)."""
    character, paths, issues = _read_for_checks(root)
    if character is None:
        return issues
    found = [i for link in character.links if link.name in paths for i in check_link(link)]
    if CHARACTER_API in root.GetAppliedSchemas():
        found += check_environment(character.environment)
    return _located(found, paths, root)


def symmetry_issues(root: Usd.Prim, tolerance: float = DEFAULT_ASYMMETRY_TOLERANCE) -> list[Issue]:
    """Left/right asymmetry warnings among the rigged links (see ``check_symmetry``)."""
    character, paths, _ = _read_for_checks(root)
    if character is None:
        return []
    return _located(check_symmetry(character, tolerance=tolerance, links=paths.keys()), paths, root)


# ---------------------------------------------------------------- UsdValidation glue

_ERROR_TYPES = {"error": UsdValidation.ValidationErrorType.Error, "warning": UsdValidation.ValidationErrorType.Warn}


def _to_errors(stage: Usd.Stage, issues: list[Issue]) -> list[UsdValidation.ValidationError]:
    return [UsdValidation.ValidationError(i.code, _ERROR_TYPES[i.severity],
                                          [UsdValidation.ValidationErrorSite(stage, Sdf.Path(i.path or "/"))],
                                          i.message) for i in issues]


def _prim_task(check: Callable[[Usd.Prim], list[Issue]], applies: Callable[[Usd.Prim], bool]) -> Callable:
    def task(prim: Usd.Prim, _time_range: object) -> list[UsdValidation.ValidationError]:
        return _to_errors(prim.GetStage(), check(prim)) if applies(prim) else []
    return task


def _is_skel_root(prim: Usd.Prim) -> bool:
    return prim.IsA(UsdSkel.Root)


def _has_modan_schema(prim: Usd.Prim) -> bool:
    schemas = prim.GetAppliedSchemas()
    return prim.IsA(UsdSkel.Root) or LINK_API in schemas or CHARACTER_API in schemas


def _skeleton_task_check(root: Usd.Prim) -> list[Issue]:
    return skeleton_structure_issues(root) + link_mapping_issues(root)


_PRIM_VALIDATORS: dict[str, tuple[Callable, str]] = {
    SKELETON_VALIDATOR: (_prim_task(_skeleton_task_check, _is_skel_root),
                         "A SkelRoot holds one Skeleton whose joints form one tree, and each joint has exactly "
                         "one MODAN link prim naming it."),
    SCHEMA_VALIDATOR: (_prim_task(schema_issues, _has_modan_schema),
                       "MODAN link and character prims author every schema attribute, a valid joint type and "
                       "the joint limit instances that fit it."),
    CHARACTER_VALIDATOR: (_prim_task(character_issues, _is_skel_root),
                          "Link masses, inertia, limits, rest pose, weights and environment values are valid."),
    SYMMETRY_VALIDATOR: (_prim_task(symmetry_issues, _is_skel_root),
                         "Left and right links agree in mass, bone length and mirrored limits within 5 %."),
}


def _stage_task(stage: Usd.Stage, _time_range: object) -> list[UsdValidation.ValidationError]:
    return _to_errors(stage, stage_metadata_issues(stage))


def register_validators() -> None:
    """Register MODAN's validators with UsdValidation (idempotent; done on import of this module)."""
    registry = UsdValidation.ValidationRegistry()
    if not registry.HasValidator(STAGE_VALIDATOR):
        registry.RegisterStageValidator(UsdValidation.ValidatorMetadata(
            name=STAGE_VALIDATOR, keywords=[VALIDATOR_KEYWORD],
            doc="Stages declare upAxis, metersPerUnit and kilogramsPerUnit and hold a SkelRoot."), _stage_task)
    for name, (task, doc) in _PRIM_VALIDATORS.items():
        if not registry.HasValidator(name):
            registry.RegisterPrimValidator(UsdValidation.ValidatorMetadata(
                name=name, keywords=[VALIDATOR_KEYWORD], doc=doc), task)


def _usd_code(error: UsdValidation.ValidationError) -> tuple[str, str]:
    """(validator name, issue code) of an error; MODAN validators' error names are the codes themselves."""
    validator = error.GetValidator()
    name = str(validator.GetMetadata().name) if validator else str(error.GetIdentifier()).rsplit(".", 1)[0]
    if name.startswith("modanValidators:"):
        return name, str(error.GetName())
    prefix = name.split(":", 1)[0].removesuffix("Validators")
    return name, f"{prefix}.{error.GetName() or name.split(':')[-1]}"


def _site(error: UsdValidation.ValidationError) -> tuple[str, str]:
    """(path, link name) of an error's first site; the link name when the site is a link prim."""
    for site in error.GetSites():
        if site.IsProperty():
            return str(site.GetProperty().GetPath()), ""
        if site.IsPrim():
            prim = site.GetPrim()
            link = _joint_of(prim).rsplit("/", 1)[-1] if LINK_API in prim.GetAppliedSchemas() else ""
            return str(prim.GetPath()), link
    return "/", ""


def _to_issue(error: UsdValidation.ValidationError) -> Issue | None:
    kind = error.GetType()
    if kind == UsdValidation.ValidationErrorType.Error:
        severity = "error"
    elif kind == UsdValidation.ValidationErrorType.Warn:
        severity = "warning"
    else:
        return None  # Info and None carry no finding
    validator, code = _usd_code(error)
    message = str(error.GetMessage()).strip().replace("\n", " ")
    if not validator.startswith("modanValidators:"):
        message = f"{message} [{validator}]"
    path, link = _site(error)
    return Issue(severity, code, path, message, link)


def _validators(names: list[str]) -> list[UsdValidation.Validator]:
    registry = UsdValidation.ValidationRegistry()
    return [v for v in registry.GetOrLoadValidatorsByName([n for n in names if registry.HasValidator(n)]) if v]


def check_stage(stage: Usd.Stage, prim_path: str | None = None, *,
                asymmetry_tolerance: float = DEFAULT_ASYMMETRY_TOLERANCE) -> CheckReport:
    """Run every consistency check on a stage.

    Args:
        stage: The stage.
        prim_path: Check only this SkelRoot and the prims under it (the stage
            metadata is always checked); default: every prim of the stage.
        asymmetry_tolerance: Relative left/right tolerance of the
            ``symmetry.*`` warnings (>= 0; default 5 %).

    Returns:
        The report; ``report.ok`` is False when any error was found.

    Raises:
        InputError: When ``prim_path`` is not a SkelRoot (the message lists
            the SkelRoots) or the tolerance is negative or not finite.
    """
    if not math.isfinite(asymmetry_tolerance) or asymmetry_tolerance < 0:
        raise InputError(f"asymmetry tolerance {asymmetry_tolerance} must be a finite number >= 0")
    register_validators()
    if prim_path:
        roots = [find_skel_root(stage, prim_path)]
        prims = list(Usd.PrimRange(roots[0]))
    else:
        prims = list(stage.Traverse())
        roots = [p for p in prims if p.IsA(UsdSkel.Root)]
    default_symmetry = asymmetry_tolerance == DEFAULT_ASYMMETRY_TOLERANCE
    registry = UsdValidation.ValidationRegistry()
    names = [n for n in MODAN_VALIDATORS[1:] if default_symmetry or n != SYMMETRY_VALIDATOR]
    names += [str(m.name) for m in registry.GetValidatorMetadataForKeyword(USDSKEL_KEYWORD)] + list(CORE_VALIDATORS)
    errors = list(registry.GetOrLoadValidatorByName(STAGE_VALIDATOR).Validate(stage))
    if prims:
        errors += list(UsdValidation.ValidationContext(_validators(names)).Validate(prims))
    issues = [issue for issue in map(_to_issue, errors) if issue is not None]
    if not default_symmetry:
        issues += [i for root in roots for i in symmetry_issues(root, asymmetry_tolerance)]
    issues.sort(key=lambda i: (i.path, i.code, i.message))
    return CheckReport(stage.GetRootLayer().identifier, tuple(issues))


def check_stage_file(path: str | os.PathLike[str], prim_path: str | None = None, *,
                     asymmetry_tolerance: float = DEFAULT_ASYMMETRY_TOLERANCE) -> CheckReport:
    """Open a USD file and run :func:`check_stage` on it.

    Raises:
        StageError: When the file is missing, not USD, or fails to open.
    """
    report = check_stage(open_stage(path), prim_path, asymmetry_tolerance=asymmetry_tolerance)
    return replace(report, stage=str(path))


register_validators()
