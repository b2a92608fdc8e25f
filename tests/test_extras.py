"""The base install is what a run needs: without the optional extra 'campaign' (dask.distributed, pandas, pyarrow,
bokeh) `marths campaign` says in one line what to install, exit status 1, while a run needs none of it."""

from __future__ import annotations

import sys

from marths.cli import main


def test_campaign_without_its_extra_names_what_to_install(monkeypatch, capsys):
    # a module set to None in sys.modules is one that cannot be imported (importlib.util.find_spec gives None)
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    assert main(["campaign", "examples/campaigns/campaign_quick.toml"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["marths: error: marths campaign needs pyarrow, distributed: pip install 'marths[campaign]' "
                   "(the test extra includes it)"]


def test_a_run_imports_none_of_the_campaign_stack(tmp_path):
    import subprocess

    code = ("import sys, marths; r = marths.run(overrides={'record': {'duration': 0.2}, 'output': "
            f"{{'dir': {str(tmp_path)!r}, 'figures': False}}}}); "
            "print(sorted(m for m in ('distributed', 'dask', 'pandas', 'pyarrow', 'bokeh') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"
