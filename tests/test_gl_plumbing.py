"""The GL plumbing every backend relies on: compile errors name the file and line they are
in (includes carry a source number), and a uniform no program declares is an error."""
import shutil

import pytest

import shaders
from backends import gl

pytestmark = pytest.mark.gl


@pytest.fixture
def ctx():
    c = gl.create_context(gl.egl_device_env())
    yield c
    c.release()


def test_a_compile_error_in_an_include_names_its_file_and_line(ctx, tmp_path, monkeypatch):
    shutil.copy(shaders.DIR / "fullscreen.vert", tmp_path)
    (tmp_path / "lib.glsl").write_text("float ok(float x) { return x; }\n\n"
                                       "flaot broken(float x) { return x; }\n")
    (tmp_path / "main.frag").write_text('// line 1\n#include "lib.glsl"\nout vec4 c;\n'
                                        "void main() { c = vec4(nope); }\n")
    monkeypatch.setattr(shaders, "DIR", tmp_path)
    with pytest.raises(gl.ShaderError, match=r"lib\.glsl:3\b"):
        gl.program(ctx, vertex_shader="fullscreen.vert", fragment_shader="main.frag")
    (tmp_path / "lib.glsl").write_text("float ok(float x) { return x; }\n")
    with pytest.raises(gl.ShaderError, match=r"main\.frag:4\b"):     # the line after it
        gl.program(ctx, vertex_shader="fullscreen.vert", fragment_shader="main.frag")


def test_a_uniform_no_program_declares_is_an_error(ctx):
    prog = gl.program(ctx, vertex_shader="fullscreen.vert", fragment_shader="resolve.frag")
    gl.set_uniforms(prog, {"u_out_rows": 2})
    assert prog["u_out_rows"].value == 2
    with pytest.raises(KeyError, match="u_out_rowz"):
        gl.set_uniforms(prog, {"u_out_rowz": 2})


def test_every_sampler_reads_its_own_unit(ctx):
    prog = gl.program(ctx, {"HAS_ACC": True}, vertex_shader="fullscreen.vert",
                      fragment_shader="resolve.frag")
    assert {k: prog[f"u_{k}"].value for k in ("acc_color", "acc_transmit", "opaque_color")} \
        == {k: gl.UNIT[k] for k in ("acc_color", "acc_transmit", "opaque_color")}
    assert len(set(gl.UNIT.values())) == len(gl.UNIT)
