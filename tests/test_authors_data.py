"""The authors' data vendored in the repository (``data/authors/``): every file is there, each
decompresses to the original bytes listed with their sha256 in the provenance README, and no
tracked file names a path outside the repository."""

from __future__ import annotations

import gzip
import hashlib
import re
import subprocess
from pathlib import Path

from nwnlib.data import authors

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "authors"


def provenance() -> dict[str, tuple[int, str, str]]:
    """file -> (bytes, sha256 of the original, stored name), from data/authors/README.md."""
    rows = re.findall(r"^\| `([^`]+)` \| (\d+) \| `([0-9a-f]{64})` \| `([^`]+)` \|$",
                      (DATA / "README.md").read_text(encoding="utf-8"), flags=re.M)
    return {name: (int(size), sha, stored) for name, size, sha, stored in rows}


def test_every_vendored_file_is_the_original():
    table = provenance()
    assert len(table) == 33                     # 32 logs and the authors' README.txt
    for name, (size, sha, stored) in table.items():
        raw = (DATA / "ShoppingMall" / stored).read_bytes()
        data = gzip.decompress(raw) if stored.endswith(".gz") else raw
        assert (len(data), hashlib.sha256(data).hexdigest()) == (size, sha), name
    on_disk = {f.name for f in (DATA / "ShoppingMall").iterdir()}
    assert on_disk == {stored for _, _, stored in table.values()}
    assert (DATA / "LICENSE").read_text().startswith("MIT License")


def test_every_preset_has_its_file():
    for name in authors.PRESETS:
        path = authors.log_path(DATA, name)
        assert path.name in {f"{Path(name).name}.txt", f"{Path(name).name}.txt.gz"}, name


def test_the_missions_the_code_uses_are_the_recovered_ones():
    """The missions of ``authors.MISSIONS`` have the languages of NOTES.md's table (where Φ
    abbreviates ``G(!y7 & !y8 & !y9 & !y10)``)."""
    from nwnlib.ltl.compare import equivalent

    notes = (DATA / "NOTES.md").read_text(encoding="utf-8")
    phi = "G(!y7 & !y8 & !y9 & !y10)"
    for k, mission in authors.MISSIONS.items():
        row = re.search(rf"^\| Dataset{k} \| `([^`]+)` \|", notes, flags=re.M)
        assert row is not None, k
        noted = row.group(1).replace("\\|", "|").replace("Φ", phi)
        assert equivalent(noted, mission).equal, (k, noted, mission)


OUTSIDE = re.compile(r"\.\./shared|/work/(?:shared|main)|/root/|/home/\w")


def test_no_tracked_file_names_a_path_outside_the_repository():
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split("\0")
    bad = []
    for f in filter(None, files):
        p = ROOT / f
        if not p.is_file() or p.suffix in (".gz", ".png", ".gif", ".pt") or f == "dvc.lock":
            continue
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line) and "OUTSIDE = re.compile" not in line:
                bad.append(f"{f}:{n}: {line.strip()[:100]}")
    assert bad == [], "\n".join(bad)
