"""Packaging and book set-up: cheap checks that the metadata files agree.

* environment.yml names the same packages as pyproject.toml (runtime + extras);
* the console script `racing-lib` is declared and points at a real function;
* every page of book/_toc.yml exists, every citation key is in references.bib;
* the book's JavaScript comes pinned from npm, and the book config names no CDN;
* .ci/run runs `make test`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import book_toc
import pytest
import yaml

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: pytest depends on tomli there
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"

# conda-forge names that differ from the PyPI name of the same package.
CONDA_TO_PYPI = {"matplotlib-base": "matplotlib", "pytorch": "torch"}
NOT_PACKAGES = {"python", "pip"}


def normalise(name: str) -> str:
    """PEP 503 normalised project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement_name(spec: str) -> str:
    """'casadi>=3.6' / 'conda-forge::numpy=1.26' / 'jupyter-book[x]==1' -> the name."""
    spec = spec.split("::")[-1].strip()
    return normalise(re.split(r"[\s<>=!~;\[]", spec, maxsplit=1)[0])


@pytest.fixture(scope="module")
def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def environment() -> dict:
    return yaml.safe_load((ROOT / "environment.yml").read_text(encoding="utf-8"))


def pyproject_names(pyproject: dict) -> set[str]:
    project = pyproject["project"]
    specs = list(project.get("dependencies", []))
    for extra in project.get("optional-dependencies", {}).values():
        specs.extend(extra)
    return {requirement_name(s) for s in specs}


def environment_names(environment: dict) -> set[str]:
    names = set()
    for item in environment.get("dependencies", []):
        if isinstance(item, dict):  # the pip: section
            for spec in item.get("pip", []):
                if not spec.strip().startswith("-"):  # -e ., --index-url ...
                    names.add(requirement_name(spec))
        else:
            name = requirement_name(str(item))
            names.add(normalise(CONDA_TO_PYPI.get(name, name)))
    return names - NOT_PACKAGES


def test_environment_yml_matches_pyproject(pyproject, environment):
    expected = pyproject_names(pyproject)
    got = environment_names(environment)
    assert got == expected, (
        "environment.yml and pyproject.toml (dependencies + all extras) differ: "
        f"only in pyproject: {sorted(expected - got)}; only in environment.yml: "
        f"{sorted(got - expected)}"
    )


def test_environment_yml_installs_the_package_and_uses_conda_forge(environment):
    assert "conda-forge" in environment.get("channels", [])
    pip = [i for i in environment["dependencies"] if isinstance(i, dict)]
    assert pip and "-e ." in pip[0].get("pip", []), "environment.yml must `pip install -e .`"
    assert any(str(d).startswith("python") for d in environment["dependencies"])


def test_environment_yml_covers_every_extra(pyproject):
    extras = set(pyproject["project"].get("optional-dependencies", {}))
    assert {"book", "test", "dev"} <= extras, f"pyproject extras: {sorted(extras)}"


def test_console_script_is_declared(pyproject):
    scripts = pyproject["project"].get("scripts", {})
    assert scripts.get("racing-lib") == "racing_lib.cli:main", scripts


def test_console_script_target_exists(pyproject):
    target = pyproject["project"]["scripts"]["racing-lib"]
    module, _, function = target.partition(":")
    path = ROOT.joinpath(*module.split(".")).with_suffix(".py")
    if not path.is_file():
        pytest.skip(f"racing-lib -> {target}, but {path.relative_to(ROOT)} is not written yet")
    assert re.search(rf"^def {function}\(", path.read_text(encoding="utf-8"), re.M), (
        f"{path.relative_to(ROOT)} defines no top-level {function}()"
    )


# --- the book ---------------------------------------------------------------------


def toc_entries() -> list[str]:
    return book_toc.entries(yaml.safe_load((BOOK / "_toc.yml").read_text(encoding="utf-8")))


def source_of(docname: str) -> Path | None:
    return book_toc.source_of(BOOK, docname)


def test_toc_lists_intro_chapters_and_errata():
    entries = toc_entries()
    assert entries[0] == "intro"
    for name in (
        "notebooks/01_vehicle_model",
        "notebooks/02_pacejka_load_sensitivity",
        "notebooks/03_drafting",
        "errata",
    ):
        assert name in entries, f"_toc.yml does not list {name}"
    assert len(entries) == len(set(entries)), f"a page is listed twice: {entries}"


@pytest.mark.parametrize("docname", toc_entries())
def test_toc_entry_exists(docname):
    assert source_of(docname) is not None, (
        f"book/_toc.yml lists {docname!r}, but book/{docname}.md/.ipynb does not exist"
    )


def test_notebooks_folder_is_linked_into_the_book():
    link = BOOK / "notebooks"
    assert link.is_symlink(), "book/notebooks must be a symlink to ../notebooks"
    assert link.resolve() == (ROOT / "notebooks").resolve()


CITE_RE = re.compile(r"\{cite(?::[a-z]+)?\}`([^`]+)`")


def _book_texts() -> dict[str, str]:
    texts = {
        p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8") for p in BOOK.glob("*.md")
    }
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text(encoding="utf-8")).get("cells", [])
        texts[nb.relative_to(ROOT).as_posix()] = "\n".join(
            "".join(c.get("source", "")) for c in cells if c.get("cell_type") == "markdown"
        )
    return texts


def test_every_citation_is_in_references_bib():
    bib = (BOOK / "references.bib").read_text(encoding="utf-8")
    keys = set(re.findall(r"^@\w+\{([^,\s]+),", bib, re.M))
    assert "kalaria2021local" in keys, "references.bib must hold the paper itself"
    missing = {
        f"{where}: {key.strip()}"
        for where, text in _book_texts().items()
        for group in CITE_RE.findall(text)
        for key in group.split(",")
        if key.strip() not in keys
    }
    assert not missing, f"cited but not in book/references.bib: {sorted(missing)}"


def test_book_javascript_is_pinned_and_locked():
    package = json.loads((BOOK / "package.json").read_text(encoding="utf-8"))
    lock = json.loads((BOOK / "package-lock.json").read_text(encoding="utf-8"))
    deps = package["dependencies"]
    assert set(deps) == {"mathjax", "requirejs", "@jupyter-widgets/html-manager"}
    for name, version in deps.items():
        assert re.fullmatch(r"\d+\.\d+\.\d+", version), f"{name} is not pinned: {version}"
    assert deps["mathjax"].startswith("3."), "the book uses MathJax 3"
    assert deps["@jupyter-widgets/html-manager"].startswith("1."), "ipywidgets 8 needs 1.x"
    assert lock["packages"][""]["dependencies"] == deps, "package-lock.json is out of date"
    for name, version in deps.items():
        assert lock["packages"][f"node_modules/{name}"]["version"] == version


def test_book_config_is_offline():
    config = yaml.safe_load((BOOK / "_config.yml").read_text(encoding="utf-8"))
    assert config["execute"]["execute_notebooks"] == "off"
    sphinx = config["sphinx"]["config"]
    assert sphinx["html_extra_path"] == ["_offline"]
    paths = [sphinx["mathjax_path"], *sphinx["nb_ipywidgets_js"]]
    for path in paths:
        assert "://" not in path and path.startswith("../vendor/"), path
    assert not config.get("launch_buttons", {}).get("thebe")
    text = (BOOK / "_config.yml").read_text(encoding="utf-8")
    assert not re.search(r"cdn\.jsdelivr|unpkg\.com|cdnjs", text)


def test_ci_runs_make_test():
    run = ROOT / ".ci" / "run"
    text = run.read_text(encoding="utf-8")
    assert text.startswith("#!/usr/bin/env bash") and "set -euo pipefail" in text
    assert re.search(r"^exec make test\b", text, re.M)


# --- README, citation, Binder ---------------------------------------------------------


def _bib_entry(text: str, key: str) -> str:
    """The BibTeX entry ``key`` of ``text``, from its @ to its closing brace."""
    start = text.index(f"{{{key},")
    start = text.rindex("@", 0, start)
    depth = 0
    for i in range(start, len(text)):
        depth += {"{": 1, "}": -1}.get(text[i], 0)
        if depth == 0 and text[i] == "}":
            return text[start : i + 1]
    raise ValueError(f"unterminated entry {key}")


def test_readme_cites_the_paper_as_references_bib_does():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    bib = (BOOK / "references.bib").read_text(encoding="utf-8")
    assert _bib_entry(readme, "kalaria2021local") == _bib_entry(bib, "kalaria2021local"), (
        "README's BibTeX of the paper differs from book/references.bib")


def test_citation_cff_describes_this_project_and_the_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors", "type", "version", "license"):
        assert cff.get(key), f"CITATION.cff has no {key}"
    assert str(cff["version"]) == tomllib.loads(
        (ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    paper = next(r for r in cff["references"] if "Global Optimised Path" in r["title"])
    entry = _bib_entry((BOOK / "references.bib").read_text(encoding="utf-8"),
                       "kalaria2021local")
    assert paper["doi"] in entry
    assert [a["family-names"] for a in paper["authors"]] == re.findall(
        r"(?:\{|and )\s*([A-Z][a-z]+),", entry)
    assert any("2109.07105" in i["value"] for i in paper["identifiers"])


def test_readme_pictures_are_committed_files():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    pictures = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", readme)
    assert pictures, "README.md shows no picture"
    for src in pictures:
        assert "://" not in src and (ROOT / src).is_file(), f"README picture {src} is missing"


def test_binder_uses_the_root_environment_yml(environment):
    """repo2docker reads binder/ (or .binder/) instead of the root when it exists; the
    root environment.yml installs the package with `-e .`, which makes repo2docker
    install it after copying the whole repository."""
    for folder in ("binder", ".binder"):
        assert not (ROOT / folder).exists(), (
            f"{folder}/ would hide the root environment.yml from repo2docker")
    pip = next(i for i in environment["dependencies"] if isinstance(i, dict))["pip"]
    assert "-e ." in pip
    assert "Binder" in (ROOT / "README.md").read_text(encoding="utf-8")
