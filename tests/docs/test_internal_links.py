"""The internal-link check of the built site, on a small synthetic site."""

from __future__ import annotations

from site_extensions import load

links = load("internal_links")


def _site(tmp_path):
    (tmp_path / "api").mkdir(parents=True)
    (tmp_path / "_static").mkdir()
    (tmp_path / "index.html").write_text(
        '<html><body><h1 id="top">Home</h1>'
        '<a href="#top">here</a> <a href="api/run.html#run-anchor">ok</a> '
        '<a href="api/run.html#gone">missing anchor</a> <a href="guide/">missing folder</a> '
        '<a href="https://example.org/x.html">external</a> <a href="mailto:a@b.c">mail</a>'
        '<link rel="stylesheet" href="_static/none.css"></body></html>'
    )
    (tmp_path / "api" / "run.html").write_text(
        '<html><body><dt id="run-anchor">run</dt><a href="../index.html#top">back</a>'
        '<a href="../index.html#nowhere">bad</a><a href="other.html">gone</a></body></html>'
    )
    (tmp_path / "_static" / "theme.html").write_text('<a href="not-checked.html">x</a>')
    return tmp_path


def test_broken_pages_and_anchors_are_listed_and_the_rest_pass(tmp_path):
    assert links.broken_links(_site(tmp_path)) == [
        "api/run.html: ../index.html#nowhere (no such anchor)",
        "api/run.html: other.html (no such file)",
        "index.html: api/run.html#gone (no such anchor)",
        "index.html: guide/ (no such file)",
    ]


def test_the_command_fails_on_a_broken_site_and_passes_a_sound_one(tmp_path, capsys):
    site = _site(tmp_path / "bad")
    assert links.main([str(site)]) == 1
    assert "api/run.html: other.html (no such file)" in capsys.readouterr().err
    sound = tmp_path / "good"
    sound.mkdir()
    (sound / "index.html").write_text('<p id="a"></p><a href="#a">a</a><a href="index.html">i</a>')
    assert links.main([str(sound)]) == 0
    assert links.main([str(tmp_path / "nothing")]) == 1
