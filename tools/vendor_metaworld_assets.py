"""Copy the Meta-World asset files that our four tasks' XML models need into mnse_jax/envs/metaworld/assets.

    python tools/vendor_metaworld_assets.py /path/to/site-packages/metaworld

Follows <include file=...> and every file= attribute (meshes, textures) from the four task XMLs, resolving mesh
and texture paths against the <compiler meshdir/texturedir> in force, and copies the closure with Meta-World's
folder layout (so the XMLs are unchanged) and its LICENSE. Run once per Meta-World version; the copied files
are committed.
"""

from __future__ import annotations

import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

TASK_XMLS = (
    "sawyer_xyz/sawyer_pick_place_v3.xml",
    "sawyer_xyz/sawyer_hammer.xml",
    "sawyer_xyz/sawyer_door_pull.xml",
    "sawyer_xyz/sawyer_assembly_peg.xml",
)
DEST = Path(__file__).resolve().parents[1] / "mnse_jax" / "envs" / "metaworld" / "assets"


def closure(assets: Path, root_xml: str) -> set[Path]:
    """Every file (relative to ``assets``) that ``root_xml`` reads, itself included."""
    root = assets / root_xml
    seen: set[Path] = set()
    meshdir = texturedir = root.parent  # compiler dirs are relative to the main model file

    def visit(path: Path) -> None:
        nonlocal meshdir, texturedir
        if path in seen:
            return
        seen.add(path)
        for el in ET.parse(path).getroot().iter():
            if el.tag == "compiler":
                meshdir = root.parent / el.get("meshdir", "") if el.get("meshdir") else meshdir
                texturedir = root.parent / el.get("texturedir", "") if el.get("texturedir") else texturedir
            file = el.get("file")
            if file is None:
                continue
            if el.tag == "include":
                visit((path.parent / file).resolve())
            elif el.tag == "mesh":
                seen.add((meshdir / file).resolve())
            elif el.tag in ("texture", "hfield", "skin"):
                seen.add((texturedir / file).resolve())
            else:
                seen.add((path.parent / file).resolve())

    visit(root.resolve())
    return {p.relative_to(assets.resolve()) for p in seen}


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit("usage: python tools/vendor_metaworld_assets.py /path/to/site-packages/metaworld")
    package = Path(sys.argv[1])
    assets = package / "assets"
    files: set[Path] = set()
    for xml in TASK_XMLS:
        files |= closure(assets, xml)
    missing = sorted(str(f) for f in files if not (assets / f).is_file())
    if missing:
        sys.exit(f"files referenced but not found: {', '.join(missing)}")
    if DEST.exists():
        shutil.rmtree(DEST)
    for f in sorted(files):
        (DEST / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(assets / f, DEST / f)
    licenses = sorted(package.parent.glob("metaworld-*.dist-info/licenses/*"))
    for lic in licenses:
        shutil.copy2(lic, DEST / "LICENSE")
    size = sum((DEST / f).stat().st_size for f in files)
    print(f"copied {len(files)} files, {size / 1e6:.1f} MB, into {DEST}")


if __name__ == "__main__":
    main()
