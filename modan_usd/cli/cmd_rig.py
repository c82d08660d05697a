"""``modan rig``: apply the MODAN schemas to an existing UsdSkel character, in a new layer."""

from __future__ import annotations

import argparse
from pathlib import Path

from modan_usd.character.humanoid import PRESET_DOFS
from modan_usd.cli.common import add_json, emit, positive_float
from modan_usd.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``rig`` subcommand."""
    p = sub.add_parser(
        "rig", help="give an existing UsdSkel character MODAN link attributes (new layer)",
        description="Estimate link attributes of a UsdSkel character (roles from joint names or the joint tree, "
                    "mass from its height, mass properties from its skinned meshes, limits from the best "
                    "matching humanoid preset) and write them to a new layer that sublayers the input. "
                    "The input, its skeleton and meshes are not changed.")
    p.add_argument("stage", metavar="STAGE", help="the UsdSkel stage (.usd/.usda/.usdc/.usdz)")
    p.add_argument("-o", "--output", required=True, metavar="PATH", help="new .usda/.usdc layer to write")
    p.add_argument("--prim", metavar="SKELROOT", help="the SkelRoot to rig (default: the first one)")
    p.add_argument("--preset", type=int, choices=PRESET_DOFS, help="humanoid preset to take attributes from "
                   "(default: the one whose roles match best)")
    p.add_argument("--mass", type=positive_float, metavar="KG", help="body mass (default: 22 kg/m^2 x height^2)")
    p.add_argument("--height", type=positive_float, metavar="M",
                   help="standing height (default: extent of the skinned meshes, or of the joints)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Rig the character and write the layer."""
    from modan_usd.usd.rig import rig_file
    from modan_usd.usd.stage_io import refuse_input_overwrite

    out = refuse_input_overwrite(args.output, args.stage)
    if out.suffix.lower() == ".usdz":
        raise InputError(f"-o '{out}' cannot be a .usdz package; use .usda or .usdc")
    result = rig_file(args.stage, out, prim_path=args.prim, dof=args.preset, mass_kg=args.mass,
                      height_m=args.height)
    character = result.character
    links = [
        {"name": link.name, "joint": link.joint_path, "role": guess.role, "role_source": guess.source,
         "mass_kg": round(link.mass_kg, 6), "mass_source": src.mass, "inertia_source": src.inertia,
         "attributes_from": src.attributes}
        for link, guess, src in zip(character.links, result.roles, result.sources, strict=True)
    ]
    counts = {k: sum(g.source == k for g in result.roles) for k in ("name", "topology", "")}
    payload = {
        "output": str(out), "input": str(Path(args.stage)), "skel_root": result.skel_root,
        "preset": character.preset, "dof": character.dof, "height_m": round(result.height_m, 6),
        "height_source": result.height_source, "total_mass_kg": round(character.total_mass_kg, 6),
        "mass_source": result.mass_source, "skinned_points": result.skinned_points, "links": links,
    }
    emit(args, payload,
         f"wrote {out}: {len(links)} links on {result.skel_root} (attributes from {character.preset}; "
         f"height {result.height_m:.3f} m from {result.height_source}, mass {character.total_mass_kg:.2f} kg "
         f"from {result.mass_source}); roles: {counts['name']} by name, {counts['topology']} by topology, "
         f"{counts['']} none")
    return 0
