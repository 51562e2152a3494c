"""docs/verdicts.md: a rule of config/verdicts.yaml changes only in a commit of its own that says why,
never in the same commit as the figures it judges (reports/). Checked on this checkout's history."""
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RULES = "src/flight_campaigns/config/verdicts.yaml"


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout


def commits_breaking_the_rule(commits: list[tuple[str, str, list[str]]]) -> list[str]:
    """(sha, message, files) of the commits that touched the rules -> the shas that also touched
    reports/ or whose message is too short to say why (under 40 characters)."""
    return [sha for sha, msg, files in commits
            if any(f.startswith("reports/") for f in files) or len(msg.strip()) < 40]


def test_the_check_catches_a_rule_changed_with_its_figures():
    assert commits_breaking_the_rule([("a", "x" * 50, [RULES, "reports/README.md"]), ("b", "tighten", [RULES]),
                                      ("c", "claim 5b: a lower bound on the last finisher, because ...", [RULES])]) == ["a", "b"]


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="not a git checkout")
def test_every_commit_of_the_rules_leaves_the_reports_alone():
    shas = _git("log", "--follow", "--format=%H", "--", RULES).split()   # across its move from flight_bringup
    commits = [(s, _git("log", "-1", "--format=%B", s), _git("show", "--name-only", "--format=", s).split())
               for s in shas]
    assert commits_breaking_the_rule(commits) == []
