"""Provenance: the commit recorded in every file is warpvdw's, never the user's repository's."""

import subprocess
import sys
from pathlib import Path

import pytest

from warpvdw.schema import git_commit

REPO = Path(__file__).resolve().parents[1]


def test_a_checkout_records_its_own_head():
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    assert git_commit().split("-dirty")[0] == head.stdout.strip()


def test_a_non_editable_install_inside_another_repository_records_no_commit(tmp_path):
    """pip install (not editable) into a folder of another git repository: the files must not
    carry that repository's HEAD (the old `git rev-parse` where the package lives did)."""
    other = tmp_path / "user-project"
    other.mkdir()
    for cmd in (["git", "init", "-q"], ["git", "-c", "user.email=a@b", "-c", "user.name=a",
                                         "commit", "-q", "--allow-empty", "-m", "theirs"]):
        subprocess.run(cmd, cwd=other, check=True)
    theirs = subprocess.run(["git", "rev-parse", "HEAD"], cwd=other, capture_output=True,
                            text=True, check=True).stdout.strip()
    site = other / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                          str(site), str(REPO)], capture_output=True, text=True, timeout=300)
    if pip.returncode != 0:
        pytest.skip(f"cannot build the package here: {pip.stderr[-300:]}")
    probe = subprocess.run([sys.executable, "-c", "import warpvdw.schema as s; "
                            "print(s.__file__); print(s.git_commit())"], cwd=other,
                           env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
                           capture_output=True, text=True, timeout=120)
    where, commit = probe.stdout.split()[-2:]
    assert where.startswith(str(site))            # the installed copy was the one imported
    assert commit != theirs and theirs not in commit
    assert commit == "unknown"
    # the example sweep files travel with the installed package (`warpvdw examples`)
    names = subprocess.run([sys.executable, "-c", "from warpvdw.examples import example_names, "
                            "example_text; print(example_names()); print(example_text('quick')"
                            ".splitlines()[0])"], cwd=other,
                           env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
                           capture_output=True, text=True, timeout=120).stdout
    assert "'phase_diagram', 'quench', 'quick'" in names and "# quick.yaml" in names
