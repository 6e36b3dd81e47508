"""The intervals quoted in the prose (README, the results pages) are copies of the committed reports.

Every ``mean [low, high]`` in ``README.md`` and ``docs/results*.md`` must appear in a report that a
``--report-only`` command rebuilds from the records (``docs/<study>/*.md``, ``docs/table1*.md``), to
the digits the prose prints, or negated (``A minus B`` quoted as ``B minus A``). The record blocks of
``tools/readme_records.py`` copy whole tables; this test covers the figures a sentence quotes, where a
hand-copy goes stale when a study grows.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROSE = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("results*.md"))]
REPORTS = sorted([*(ROOT / "docs").glob("*/*.md"), *(ROOT / "docs").glob("table1*.md")])
NUMBER = r"[+−-]?\d+(?:\.\d+)?"
INTERVAL = re.compile(rf"({NUMBER}) \[({NUMBER}), ({NUMBER})\]")

# Figures the prose quotes as superseded, each said so in its sentence: they are no longer in a report.
SUPERSEDED = {
    "+0.012 [+0.004, +0.021]": "the ablation's native-critic AUC success at 6 of its 10 seeds",
    "−4.27 [−10.44, +1.94]": "br-TD3-n on the easy preset against br-TD3-d's early records, before they were retrained",
}


def _value(text: str) -> float:
    return float(text.replace("−", "-"))


def _digits(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def _close(values: tuple[float, ...], quoted: tuple[float, ...], digits: tuple[int, ...]) -> bool:
    # Within half a unit of the quoted last digit: rounding half up or half to even both copy a figure.
    return all(abs(v - q) <= 0.5 * 10.0 ** -d + 1e-9 for v, q, d in zip(values, quoted, digits, strict=True))


@functools.cache  # the same reports for every prose page
def _report_intervals() -> list[tuple[float, float, float, int]]:
    """Every interval of the committed reports, with the fewest digits among its three numbers."""
    out = []
    for path in REPORTS:
        for m in INTERVAL.finditer(re.sub(r"\s+", " ", path.read_text())):
            out.append((*(_value(g) for g in m.groups()), min(_digits(g) for g in m.groups())))
    return out


def _quoted(path: str) -> list[str]:
    return [m.group(0) for m in INTERVAL.finditer(re.sub(r"\s+", " ", (ROOT / path).read_text()))]


def _matches(quoted: str, reports: list[tuple[float, float, float, int]]) -> bool:
    parts = INTERVAL.fullmatch(quoted)
    assert parts is not None
    digits = tuple(_digits(g) for g in parts.groups())
    want = tuple(_value(g) for g in parts.groups())
    return any(report_digits >= max(digits)
               and (_close((mean, low, high), want, digits) or _close((-mean, -high, -low), want, digits))
               for mean, low, high, report_digits in reports)


def test_the_checker_tells_a_copied_figure_from_a_stale_one() -> None:
    """Rounded, negated and verbatim copies match; a changed digit or fewer report digits do not."""
    reports = [(-186.41, -197.71, -175.10, 2), (-4.01, -4.58, -3.28, 2)]
    assert _matches("−186.4 [−197.7, −175.1]", reports)
    assert _matches("4.01 [3.28, 4.58]", reports)  # B minus A
    assert _matches("−4.01 [−4.58, −3.28]", reports)
    assert _matches("−186.4 [−197.7, −175.1]", [(-186.41, -197.71, -175.15, 2)])  # half up
    assert _matches("−186.4 [−197.7, −175.2]", [(-186.41, -197.71, -175.15, 2)])  # half to even
    assert not _matches("−186.4 [−197.7, −175.3]", reports)
    assert not _matches("−186.410 [−197.710, −175.100]", reports)  # more digits than the report has


@pytest.mark.parametrize("path", PROSE)
def test_every_quoted_interval_is_in_a_committed_report(path: str) -> None:
    reports = _report_intervals()
    quoted = _quoted(path)
    stale = sorted({q for q in quoted if q not in SUPERSEDED and not _matches(q, reports)})
    assert not stale, f"{path}: intervals found in no committed report (stale copies?): {stale}"


def test_the_superseded_figures_are_still_quoted() -> None:
    """An entry of SUPERSEDED that no page quotes any more is dead weight: drop it."""
    quoted = {q for path in PROSE for q in _quoted(path)}
    assert set(SUPERSEDED) <= quoted, sorted(set(SUPERSEDED) - quoted)
