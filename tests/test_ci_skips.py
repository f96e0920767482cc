"""The CI rule on skips (``tests/_ci.py``): under ``CI=true`` a skip is a failure.

Each case runs a tiny inner test session with the rule's hooks, once with ``CI=true`` and once
without ``CI``.
"""

from __future__ import annotations

import pytest

pytest_plugins = ["pytester"]

INI = """
[pytest]
markers =
    may_skip: a skip that CI=true accepts
"""


def run(pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch, ci: str | None, src: str):
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    pytester.makeini(INI)
    pytester.makepyfile(test_inner=src)
    # _ci is already imported (by the outer conftest), so it cannot be assertion-rewritten
    return pytester.runpytest("-p", "_ci", "-ra", "-W", "ignore::pytest.PytestAssertRewriteWarning")


SKIPS = {
    "skip": "import pytest\n\ndef test_a():\n    pytest.skip('no tool')\n",
    "skipif": "import pytest\n\n@pytest.mark.skipif(True, reason='no tool')\ndef test_a():\n"
    "    pass\n",
    "fixture": "import pytest\n\n@pytest.fixture\ndef tool():\n    pytest.skip('no tool')\n\n"
    "def test_a(tool):\n    pass\n",
    "importorskip": "import pytest\n\ndef test_a():\n"
    "    pytest.importorskip('clearmon_no_such_module')\n",
    "require": "from _ci import require\n\ndef test_a():\n    require(False, 'no tool')\n",
}


@pytest.mark.parametrize("kind", sorted(SKIPS))
class TestSkipIsAFailureUnderCI:
    def test_skips_without_ci(self, pytester, monkeypatch, kind):
        run(pytester, monkeypatch, None, SKIPS[kind]).assert_outcomes(skipped=1)

    def test_skips_when_ci_is_false(self, pytester, monkeypatch, kind):
        run(pytester, monkeypatch, "false", SKIPS[kind]).assert_outcomes(skipped=1)

    @pytest.mark.parametrize("ci", ["true", "1", "TRUE"])
    def test_fails_under_ci(self, pytester, monkeypatch, kind, ci):
        res = run(pytester, monkeypatch, ci, SKIPS[kind])
        outcomes = res.parseoutcomes()
        assert outcomes.get("skipped", 0) == 0, outcomes
        assert outcomes.get("failed", 0) + outcomes.get("errors", 0) == 1, outcomes
        assert res.ret == pytest.ExitCode.TESTS_FAILED
        res.stdout.fnmatch_lines(["*no tool*" if kind != "importorskip" else "*clearmon_no_such*"])


def test_require_names_ci_in_its_failure(pytester, monkeypatch):
    res = run(pytester, monkeypatch, "true", SKIPS["require"])
    res.assert_outcomes(failed=1)
    res.stdout.fnmatch_lines(["*CI=true requires this test to run, but no tool*"])


def test_require_passes_when_the_requirement_holds(pytester, monkeypatch):
    src = "from _ci import require\n\ndef test_a():\n    require(True, 'no tool')\n"
    run(pytester, monkeypatch, "true", src).assert_outcomes(passed=1)


def test_may_skip_is_allowed_under_ci(pytester, monkeypatch):
    src = (
        "import pytest\n\n@pytest.mark.may_skip\nclass TestCompose:\n"
        "    def test_a(self):\n        pytest.skip('no docker')\n"
    )
    run(pytester, monkeypatch, "true", src).assert_outcomes(skipped=1)


def test_module_level_skip_fails_collection_under_ci(pytester, monkeypatch):
    src = "import pytest\n\npytest.skip('no tool', allow_module_level=True)\n"
    run(pytester, monkeypatch, None, src).assert_outcomes(skipped=1)
    res = run(pytester, monkeypatch, "true", src)
    assert res.ret == pytest.ExitCode.INTERRUPTED  # a collection error stops the run
    res.stdout.fnmatch_lines(["*skipped under CI=true: no tool*"])


def test_xfail_stays_xfail_under_ci(pytester, monkeypatch):
    src = "import pytest\n\n@pytest.mark.xfail(reason='known')\ndef test_a():\n    assert 0\n"
    run(pytester, monkeypatch, "true", src).assert_outcomes(xfailed=1)
