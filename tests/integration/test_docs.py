"""The documentation cannot drift from the code: the site builds strictly, README stays a front
page, the architecture page's picture and layout match the source, and the commands the README
tour and the how-tos mark `<!-- runnable -->` run (on the tiny benchmark, one epoch): each page's
blocks in one shell, in order, as a reader runs them, and the pages side by side."""

import os
import re
import shlex
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import grimp
import pytest

_IMPORTS = grimp.build_graph("svae_lab")  # the package's import graph, as lint-imports sees it
MODULES = sorted(_IMPORTS.modules)
GRAPH = {module: _IMPORTS.find_modules_directly_imported_by(module) for module in MODULES}

ROOT = Path(__file__).parents[2]
DOCS = ROOT / "docs"
PACKAGE = ROOT / "src" / "svae_lab"
MARKER = "<!-- runnable -->"
# What a runnable command gets so that the test is quick: the tiny benchmark and one epoch.
# The simulator's overrides go first (argparse reads its positionals in one run), Hydra's last.
FIRST = {"svae_lab.simulate": ["simulator=tiny"]}
LAST = {"svae_lab.train": ["trainer.max_epochs=1", "trainer.enable_progress_bar=false"]}


def runnable_blocks(path: Path) -> list[tuple[str, str]]:
    """(language, code) of every fenced block right after a `<!-- runnable -->` line."""
    pattern = re.escape(MARKER) + r"\s*\n```(\w+)\n(.*?)\n```"
    return re.findall(pattern, path.read_text(), flags=re.S)


def quick_command(line: str) -> list[str]:
    """One shell line as arguments (comments dropped), `python` this interpreter, the FIRST and
    LAST overrides put into the commands that take them."""
    words = shlex.split(line, comments=True)
    if words[:1] == ["python"]:
        words[0] = sys.executable
        if words[1:2] == ["-m"]:
            words[3:3] = FIRST.get(words[2], [])
            words += LAST.get(words[2], [])
    return words


def shell_commands(code: str) -> list[list[str]]:
    joined = re.sub(r"\\\n\s*", " ", code)
    return [quick_command(line) for line in joined.splitlines() if line.strip()]


def pages_with_runnable_blocks() -> list[Path]:
    pages = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
    return [page for page in pages if runnable_blocks(page)]


def page_script(page: Path) -> str:
    """The page's runnable blocks as one bash script, in order; it stops at the first command
    that fails and names it."""
    lines = ["set -e", "trap 'echo \"failed: $BASH_COMMAND\" >&2' ERR"]
    for language, code in runnable_blocks(page):
        commands = shell_commands(code) if language == "bash" else [[sys.executable, "-c", code]]
        lines += [shlex.join(command) for command in commands]
    return "\n".join(lines) + "\n"


def test_readme_is_a_front_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    dates = re.findall(r"\b20\d\d-\d\d-\d\d\b", text)
    hashes = re.findall(r"`[0-9a-f]{7,40}`", text)
    assert len(dates) <= 1 and len(hashes) <= 1, (dates, hashes)  # the results stamp only


def test_the_tour_and_the_how_tos_have_runnable_commands():
    names = {page.name for page in pages_with_runnable_blocks()}
    assert {"README.md", "export-predict-stream.md", "new-robot.md", "import-logs.md"} <= names


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    """`mkdocs build --strict`: a broken link, anchor or API reference fails the build."""
    mkdocs = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)]
    done = subprocess.run(mkdocs, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]
    reference = (tmp_path / "reference" / "configuration" / "index.html").read_text()
    for key in ("robot.lidar.n_beams", "data.batch_size", "loss.alpha_basis", "max_epochs"):
        assert key.split(".", 1)[-1] in reference, key
    assert 'class="mermaid"' in (tmp_path / "architecture" / "index.html").read_text()


@pytest.fixture(scope="module")
def page_runs(request, tmp_path_factory, new_store) -> Iterator[dict[str, tuple]]:
    """The script of every page whose test is selected, all started at once: the pages share
    nothing, so they share the cores instead of taking turns. Each runs in a folder of its own
    with its own MLflow store and dataset cache, its output in a file (a pipe left unread while
    another page is awaited would fill and stall it), in a process group of its own, killed
    whole if it is still running at the end."""
    pages = {
        item.callspec.params["page"]
        for item in request.session.items
        if "page_runs" in item.fixturenames
    }
    runs = {}
    try:
        for page in sorted(pages):
            folder = tmp_path_factory.mktemp(page.stem)
            env = dict(
                os.environ,
                MLFLOW_TRACKING_URI=new_store(folder / "mlruns" / "mlflow.db"),
                SVAE_LAB_CACHE=str(folder / "cache"),
                PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
            )
            log = folder / "output.log"
            with log.open("w") as output:
                process = subprocess.Popen(
                    ["bash", "-c", page_script(page)], cwd=folder, env=env, stdout=output,
                    stderr=subprocess.STDOUT, start_new_session=True,
                )  # fmt: skip
            runs[page.name] = (process, log)
        yield runs
    finally:
        for process, _ in runs.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


@pytest.mark.slow
@pytest.mark.parametrize("page", pages_with_runnable_blocks(), ids=lambda page: page.name)
def test_runnable_commands_run(page: Path, page_runs) -> None:
    """Each page's runnable blocks, in order, in one shell."""
    process, log = page_runs[page.name]
    process.wait(timeout=1800)
    assert process.returncode == 0, log.read_text()[-4000:]


# --- the architecture page against the source ----------------------------------------------


def diagram() -> tuple[dict[str, str], set[tuple[str, str]]]:
    """The mermaid block of docs/architecture.md: module → box, and the arrows between boxes."""
    text = (DOCS / "architecture.md").read_text()
    block = text.split("```mermaid", 1)[1].split("```", 1)[0]
    boxes = {}
    for box, label in re.findall(r'^\s*(\w+)\["(.*?)"\]', block, flags=re.M):
        for name in label.split("<br>", 1)[1].split(" · "):
            boxes[name.strip()] = box
    arrows = set(re.findall(r"^\s*(\w+) --> (\w+)", block, flags=re.M))
    return boxes, arrows


def unit(module: str) -> str:
    """`svae_lab.data.runlog` → `data`; the package itself → `svae_lab`."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_the_architecture_diagram_is_the_import_graph():
    boxes, arrows = diagram()
    units = {unit(module) for module in MODULES}
    assert units - boxes.keys() == set(), "add these modules to a box of the diagram"
    assert boxes.keys() - units == set(), "the diagram names modules the package lacks"
    imports = {
        (boxes[unit(module)], boxes[unit(other)])
        for module, others in GRAPH.items()
        for other in others
        if boxes[unit(module)] != boxes[unit(other)] and boxes[unit(other)] != "base"
    }
    assert imports - arrows == set(), "draw these imports in the diagram"
    assert arrows - imports == set(), "the diagram draws imports the source does not make"


def layout_entries() -> dict[str, set[str]]:
    """The names the layout block lists: top-level folders, and the entries of src/svae_lab/."""
    text = (DOCS / "architecture.md").read_text()
    block = text.split("## What each package owns", 1)[1].split("```", 2)[1]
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
        if (path.is_dir() and path.name != "__pycache__")
        or (path.suffix == ".py" and path.name != "__init__.py")
    }
    assert in_tree - listed == set(), "add these to docs/architecture.md's layout"
    assert listed - in_tree == set(), "docs/architecture.md's layout names what the tree lacks"


def test_every_top_level_folder_the_layout_names_exists():
    for name in layout_entries()["top"]:
        assert (ROOT / name).exists(), name


def test_no_code_cites_a_document_outside_the_repository():
    for folder in ("src", "conf", "tests", "benchmarks", "scripts"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in {".py", ".yaml", ".sh", ".c"}:
                assert "DESIGN" + ".md" not in path.read_text(), path
