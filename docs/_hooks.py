"""MkDocs hook: the benchmark figures and results live in benchmarks/results/ (where the
benchmarks write them); the site serves them under results/ so that the pages can show them
without a second copy in docs/."""

from pathlib import Path

from mkdocs.structure.files import File

RESULTS = Path(__file__).resolve().parent.parent / "benchmarks" / "results"


def on_files(files, config):
    for path in sorted(RESULTS.rglob("*")):
        if path.suffix in {".png", ".json"} and path.is_file():
            relative = path.relative_to(RESULTS.parent).as_posix()  # results/...
            files.append(
                File(relative, str(RESULTS.parent), config["site_dir"], config["use_directory_urls"])
            )
    return files
