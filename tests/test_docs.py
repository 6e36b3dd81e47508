"""The documentation site builds without a warning and its API reference holds every public name.

``make docs`` builds the HTML (``docs/_build/html``, warnings as errors) and ``make test`` runs it;
this test reads the same sources with Sphinx's ``dummy`` builder (every page parsed, every link and
reference resolved, every docstring imported; no HTML written), so a broken link, a page left out
of every toctree or a docstring that reStructuredText cannot read fails here too.
"""

from __future__ import annotations

import inspect
import io
from pathlib import Path

import pytest

import envs
import sb3_br

sphinx_application = pytest.importorskip("sphinx.application", reason="the docs extra: pip install -e '.[docs]'")

DOCS = Path(__file__).resolve().parents[1] / "docs"
# Sphinx 9 deprecates attributes that myst-parser still reads: not this project's warnings.
pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> sphinx_application.Sphinx:
    from sphinx.util.console import nocolor

    nocolor()  # plain warning text in the assertion message
    out = tmp_path_factory.mktemp("docs")
    warnings = io.StringIO()
    app = sphinx_application.Sphinx(
        str(DOCS), str(DOCS), str(out / "dummy"), str(out / "doctrees"), "dummy",
        status=None, warning=warnings, freshenv=True, warningiserror=True, keep_going=True,
    )
    app.build()
    app.warnings_text = warnings.getvalue()  # type: ignore[attr-defined]
    return app


def test_the_site_builds_without_a_warning(built: sphinx_application.Sphinx):
    assert built.statuscode == 0 and built.warnings_text == "", built.warnings_text
    pages = set(built.env.found_docs)
    # Every page the README and docs/ had before the site: the guides, the algorithms, the results, the reports.
    for page in ("index", "installation", "getting_started", "algorithms", "equations", "notes", "design",
                 "deviations", "results", "results_demo", "results_performance", "results_table1",
                 "results_studies", "table1", "table1_budget003", "sensitivity/sensitivity", "competitive/competitive",
                 "environments", "api", "guides/team", "guides/multi_agent",
                 "guides/competitive", "guides/zoo", "guides/reproduce", "guides/studies", "guides/deployment",
                 "guides/scale_out", "guides/rendering"):
        assert page in pages, page


@pytest.mark.parametrize("module", [sb3_br, envs], ids=["sb3_br", "envs"])
def test_the_api_reference_documents_every_public_name(built: sphinx_application.Sphinx, module):
    documented = built.env.get_domain("py").objects
    for name in module.__all__:
        obj = getattr(module, name)
        full = obj.__name__ if inspect.ismodule(obj) else f"{module.__name__}.{name}"
        assert full in documented, f"{full} is public but not in the API reference"
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert inspect.getdoc(obj), f"{full} has no docstring"


def test_the_team_entry_shows_the_loop_it_inherits(built: sphinx_application.Sphinx):
    """``learn`` and ``predict`` live in TeamRollout, a private mixin: they must still show under TeamAlgorithm."""
    documented = built.env.get_domain("py").objects
    for method in ("learn", "predict", "predict_normalized", "train_agents", "save", "load"):
        assert f"sb3_br.TeamAlgorithm.{method}" in documented, method
