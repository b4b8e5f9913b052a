"""README's layout section names what is in the tree, and the tree holds what it names."""

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
PACKAGE = ROOT / "src" / "svae_lab"


def layout_entries() -> dict[str, set[str]]:
    """The names the layout block lists: top-level folders, and the entries of src/svae_lab/."""
    text = (ROOT / "README.md").read_text()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    top, package = set(), set()
    for line in block.splitlines():
        match = re.match(r"^( *)(\S+)", line)
        if not match or match.group(2) in {"src/svae_lab/"}:
            continue
        name = match.group(2)
        if len(match.group(1)) == 0:
            top.add(name.rstrip("/"))
        elif len(match.group(1)) == 2:
            package.add(name.rstrip("/"))
    return {"top": top, "package": package}


def test_every_module_and_package_of_svae_lab_is_in_the_layout():
    listed = layout_entries()["package"]
    in_tree = {
        path.name
        for path in PACKAGE.iterdir()
        if (path.is_dir() and (path / "__init__.py").is_file())
        or (path.suffix == ".py" and path.name != "__init__.py")
    }
    assert in_tree - listed == set(), "add these to README's layout section"
    assert listed - in_tree == set(), "README's layout names what the tree lacks"


def test_every_top_level_folder_the_layout_names_exists():
    for name in layout_entries()["top"]:
        assert (ROOT / name).exists(), name
