"""The GLSL include expander (no GL needed): line numbers name file and line, and an include
inside a conditional -- whose text would vanish for every later includer -- is refused."""
import pytest

import shaders


def test_lines_are_numbered_by_file(tmp_path, monkeypatch):
    (tmp_path / "a.glsl").write_text("float a;\n")
    (tmp_path / "m.frag").write_text('#include "a.glsl"\nvoid main() {}\n')
    monkeypatch.setattr(shaders, "DIR", tmp_path)
    src = shaders.source("m.frag")
    assert "#line 10001" in src and "#line 20001" in src and "#line 20002" in src
    assert shaders.explain("0:10001(3): error: x") == "a.glsl:1: error: x"
    assert shaders.explain("0(20002) : error C0000: y") == "m.frag:2 : error C0000: y"


def test_an_include_inside_a_conditional_is_refused(tmp_path, monkeypatch):
    (tmp_path / "a.glsl").write_text("float a;\n")
    (tmp_path / "m.frag").write_text('#ifdef X\n#include "a.glsl"\n#endif\nvoid main() {}\n')
    monkeypatch.setattr(shaders, "DIR", tmp_path)
    with pytest.raises(ValueError, match=r"m\.frag:2: #include inside #if"):
        shaders.source("m.frag")


def test_every_shipped_shader_expands():
    for name in shaders.files():
        assert shaders.source(name).startswith("#version 450 core")
