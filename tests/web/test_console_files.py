"""The console's files as served: no build step, no inline scripts, every module preloaded."""

from __future__ import annotations

import re

from browser import REPO

WEB = REPO / "web"


def test_index_has_no_inline_script_and_preloads_every_module():
    html = (WEB / "index.html").read_text()
    scripts = re.findall(r"<script([^>]*)>(.*?)</script>", html, flags=re.S)
    assert scripts == [(' type="module" src="js/main.js"', "")]
    assert not re.search(r"\son[a-z]+=", html), "no inline event handlers"
    preloaded = set(re.findall(r'<link rel="modulepreload" href="([^"]+)">', html))
    modules = {str(p.relative_to(WEB)) for p in (WEB / "js").rglob("*.js")} - {"js/main.js"}
    assert preloaded == modules


def test_modules_import_only_relative_files_that_exist():
    for module in (WEB / "js").rglob("*.js"):
        for target in re.findall(r'^import .* from "([^"]+)";$', module.read_text(), flags=re.M):
            assert target.startswith("./") or target.startswith("../"), (module, target)
            assert (module.parent / target).resolve().is_file(), (module, target)
