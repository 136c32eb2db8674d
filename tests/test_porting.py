"""docs/porting.md as a student who did the lab in GL reads it: the map first, every GL call the lab names in a
table beside its Vulkan counterpart and a vkd20 location, the first-compile errors exactly as glslangValidator
prints them, and no quote that leaves out a call its prose names."""

from __future__ import annotations

import io
import re
import shutil
import subprocess
import tokenize
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
PORTING = (ROOT / "docs" / "porting.md").read_text()
LAB_TEXT = ROOT.parent / "shared" / "seeds" / "000_1bdb1a1b6f01b558.txt"

# The GL calls the lab text names (`gl` + a capital), as they are spelled there (glGenerateMipMap is its
# misspelling, erratum 1; glTexParameter its `glTexParameter*`). Kept here because the lab text is not part of
# the repository; where it is at hand, test_the_lab_names_exactly_these_calls checks the list against it.
LAB_GL_CALLS = ("glActiveTexture", "glAttachShader", "glBindTexture", "glCompileShader", "glCreateShader",
                "glGenTextures", "glGenerateMipMap", "glGetUniformLocation", "glShaderSource", "glTexImage2D",
                "glTexParameter", "glTexParameteri", "glUniform1i")


def _table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|") and not set(line) <= set("|-: ")]


@pytest.mark.skipif(not LAB_TEXT.exists(), reason="the lab text is not beside this checkout")
def test_the_lab_names_exactly_these_calls():
    assert sorted(set(re.findall(r"\bgl[A-Z]\w*", LAB_TEXT.read_text()))) == sorted(LAB_GL_CALLS)


@pytest.mark.parametrize("call", LAB_GL_CALLS)
def test_every_gl_call_of_the_lab_has_a_row_with_its_vulkan_counterpart_and_a_vkd20_location(call):
    rows = [r for r in _table_rows(PORTING) if call in r]
    good = [r for r in rows if re.search(r"\bvk[A-Z]\w*|\bVk[A-Z]\w*|\bVK_\w+|nothing", r)
            and re.search(r"\w+\.(py|glsl|frag|vert|tesc|tese)\b", r)]
    assert good, f"no table row of porting.md maps {call} to Vulkan and a vkd20 file"


def test_the_port_s_first_3_1_step_comes_within_the_first_60_lines_and_the_map_later():
    """Issue 52: the page leads with the path from a blank file (the numbered 3.1 checklist, each step linked to
    its lines in both programs), the production renderer's map after it."""
    lines = PORTING.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("| 1 |"))
    assert first < 60, f"the checklist's step 1 is at line {first + 1}"
    row = lines[first]
    assert "lab3_1_gl.py#L" in row and "lab3_1_vk.py#L" in row and "::" in row
    assert first < next(i for i, line in enumerate(lines) if line.startswith("## The map"))


def test_the_checklist_links_land_on_their_steps():
    """Each of the checklist's line links opens on its step's header in the program it names."""
    links = re.findall(r"\]\(\.\./examples/port/(lab3_1_\w+\.py)#L(\d+)-L(\d+)\)", PORTING)
    assert len(links) >= 20
    for program, a, b in links:
        text = (ROOT / "examples" / "port" / program).read_text().splitlines()
        assert text[int(a) - 1].startswith("# ---- ") and int(b) <= len(text), (program, a)


# (the lab's line, as a whole shader around it) -> the error glslangValidator prints for it
FIRST_COMPILE = {
    "in vec2 uv_coords;": "#version 450\nin vec2 uv_coords;\nlayout(location = 0) out vec4 c;\n"
                          "void main() { c = vec4(uv_coords, 0.0, 1.0); }\n",
    "uniform sampler2D tex_sampler;": "#version 450\nlayout(location = 0) out vec4 c;\n"
                                      "uniform sampler2D tex_sampler;\n"
                                      "void main() { c = texture(tex_sampler, vec2(0.5)); }\n",
    "uniform float shininess;": "#version 450\nlayout(location = 0) out vec4 c;\nuniform float shininess;\n"
                                "void main() { c = vec4(shininess); }\n",
    "gl_VertexID": "#version 450\nvoid main() { gl_Position = vec4(float(gl_VertexID)); }\n",
    "texture2D(tex_sampler, uv)": "#version 450\nlayout(location = 0) out vec4 c;\n"
                                  "layout(binding = 0) uniform sampler2D tex_sampler;\n"
                                  "void main() { c = texture2D(tex_sampler, vec2(0.5)); }\n",
}


@pytest.mark.parametrize("line", sorted(FIRST_COMPILE))
def test_the_first_compile_box_shows_glslangs_own_errors(tmp_path, line):
    glslang = shutil.which("glslangValidator")
    assert glslang, "glslangValidator is missing: apt install glslang-tools"
    stage = "vert" if "gl_VertexID" in line else "frag"
    src = tmp_path / f"lab.{stage}"
    src.write_text(FIRST_COMPILE[line])
    p = subprocess.run([glslang, "-V", str(src), "-o", str(tmp_path / "lab.spv")], capture_output=True, text=True)
    assert p.returncode != 0
    errors = [m.group(1).strip() for m in re.finditer(r"ERROR: [^:]+:\d+: (.+)", p.stdout)
              if "compilation terminated" not in m.group(1)]
    assert errors, p.stdout
    rows = [r for r in _table_rows(PORTING) if f"`{line}" in r or line in r]
    assert any(f"`{errors[0]}`" in r for r in rows), f"porting.md does not show glslang's error {errors[0]!r}"


QUOTE = re.compile(r"<!-- quote: (\S+) -->\n```\w*\n(.*?)\n```", re.DOTALL)
CALL = re.compile(r"`((?:vk|gl)[A-Z]\w*)")


def _code_only(path: Path) -> str:
    """A source without its comments and strings (Python) or comments (GLSL): the calls it makes."""
    text = path.read_text()
    if path.suffix != ".py":
        return re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.DOTALL)
    keep = [t.string for t in tokenize.generate_tokens(io.StringIO(text).readline)
            if t.type not in (tokenize.COMMENT, tokenize.STRING)]
    return " ".join(keep)


def test_a_quote_does_not_leave_out_a_call_its_prose_names():
    """The paragraph just before a quote names API calls in backticks; each that the quoted file has must be
    in the quote (a quote of the frame loop may not elide the bind its prose talks about)."""
    missing = []
    for doc in sorted((ROOT / "docs").glob("*.md")):
        text = doc.read_text()
        for m in QUOTE.finditer(text):
            before = text[:m.start()].rstrip("\n")
            prose = before[before.rfind("\n\n") + 2:] if "\n\n" in before else before
            if prose.lstrip().startswith(("```", "<!--")):
                continue                         # a quote right after a quote: its prose is the first's
            source = _code_only(ROOT / m.group(1))
            for call in set(CALL.findall(prose)):
                if re.search(rf"\b{call}\b", source) and not re.search(rf"\b{call}\b", m.group(2)):
                    missing.append(f"{doc.name}: the prose before the quote of {m.group(1)} names {call}")
    assert not missing, "\n".join(missing)


def test_the_mistakes_gallery_shows_each_mistake(renderer):
    """docs/img/porting-mistakes.png's claims, at 96x96: the unflipped projection mirrors the silhouette
    vertically; the twin with Vulkan's `cw` TES loses the die's front; GL's default MIN_FILTER on one level
    samples black."""
    from vkd20.gl.renderer import GLRenderer
    from vkd20.report.mistakes import gallery

    panels = dict(gallery(renderer, GLRenderer, size=96))
    for img in panels.values():
        assert np.isfinite(img).all()
    right, unflipped = panels["right (Vulkan)"], panels["projection without the y flip"]
    background = right[0, 0, :3]
    mask = lambda img: np.abs(img[..., :3] - background).sum(-1) > 1e-3      # noqa: E731
    assert (mask(unflipped) != np.flipud(mask(right))).mean() < 0.01
    assert np.abs(unflipped - right).mean() > 0.02
    ccw, cw = panels["GL: the lab's ccw TES"], panels["GL: Vulkan's cw TES kept"]
    assert np.abs(ccw - cw).mean() > 0.05
    black = panels["GL: default MIN_FILTER, 1 level"]
    die = mask(right)
    assert np.median(black[die][:, :3]) < 0.02 < 0.3 < np.median(right[die][:, :3])


def test_the_errors_the_review_found_stay_fixed():
    """Issue 38's four: the sampler is not "immutable" (Vulkan's word for one baked into the set layout), the
    windowed port's present semaphore belongs to the swapchain image, its pipelines are rebuilt for the
    swapchain's format, and the twin's docstrings say what its code does."""
    for m in re.finditer(r"immutable", PORTING, re.IGNORECASE):
        assert "pImmutableSamplers" in PORTING[m.start() - 300:m.end() + 300]
    window = PORTING[PORTING.index("## What a windowed port adds"):]
    window = window[:window.index("\n## ", 10)]
    assert "one per image" in window and re.search(r"not\s+compatible", window)
    shaders_doc = (ROOT / "vkd20" / "gl" / "shaders.py").read_text().split('"""')[1]
    assert re.search(r"`gl_VertexIndex` is `gl_VertexID` in GL: both include", shaders_doc)
    renderer_code = (ROOT / "vkd20" / "gl" / "renderer.py").read_text()
    doc, code = renderer_code.split('"""')[1], _code_only(ROOT / "vkd20" / "gl" / "renderer.py")
    assert ("glFlush" in doc) == ("glFlush" in code) and ("glFinish" in doc) == ("glFinish" in code)


def _bits(vk, prefix: str, name: str) -> int:
    return 0 if name == "0" else getattr(vk, f"VK_{prefix}_{name}_BIT")


def test_the_frame_sync_figure_is_what_a_frame_records(monkeypatch):
    """docs/img/frame-sync.png (vkd20.report.diagrams.FRAME_SYNC): every barrier it draws is recorded by a real
    frame, the render pass's final layout and dependency included, on the in-place and the copied upload."""
    from vkd20.gpu import memory
    from vkd20.gpu.vk import vk
    from vkd20.renderer import Renderer
    from vkd20.report.diagrams import FRAME_SYNC
    from vkd20.scene.schema import load_scene, with_overrides

    recorded, passes, begins = [], [], []
    barrier, create_pass = vk.vkCmdPipelineBarrier, vk.vkCreateRenderPass

    def record_barrier(cb, src, dst, flags, nm, mem, nb, bufs, ni, imgs):
        for b in bufs or []:
            recorded.append((None, None, src, b.srcAccessMask, dst, b.dstAccessMask))
        for b in imgs or []:
            recorded.append((b.oldLayout, b.newLayout, src, b.srcAccessMask, dst, b.dstAccessMask))
        return barrier(cb, src, dst, flags, nm, mem, nb, bufs, ni, imgs)

    def record_pass(device, info, alloc):
        attachments = [info.pAttachments[i] for i in range(info.attachmentCount)]
        deps = [info.pDependencies[i] for i in range(info.dependencyCount)]
        sub = info.pSubpasses[0]
        refs = [sub.pColorAttachments[0], sub.pDepthStencilAttachment]
        begins.append(({(attachments[r.attachment].initialLayout, r.layout) for r in refs},
                       any(d.srcSubpass == vk.VK_SUBPASS_EXTERNAL for d in deps)))
        passes.append(([a.finalLayout for a in attachments],
                       [(d.srcStageMask, d.srcAccessMask, d.dstStageMask, d.dstAccessMask) for d in deps]))
        return create_pass(device, info, alloc)

    monkeypatch.setattr(vk, "vkCmdPipelineBarrier", record_barrier)
    monkeypatch.setattr(vk, "vkCreateRenderPass", record_pass)
    scene = with_overrides(load_scene("lab3-1-texture"), size=[16, 16])
    for in_place in (True, False):
        if not in_place:
            monkeypatch.setattr(memory, "_writable_in_place", lambda ctx, spec: False)
        with Renderer(validation=True) as r:
            r.render(scene)
            assert not r.validation_messages
    for b in FRAME_SYNC:
        want = (b.src[0] and _bits(vk, "PIPELINE_STAGE", b.src[0]), _bits(vk, "ACCESS", b.src[1]),
                _bits(vk, "PIPELINE_STAGE", b.dst[0]), _bits(vk, "ACCESS", b.dst[1]))
        if b.when == "render pass begins":       # initialLayout -> the subpass's, by the implicit dependency
            want_layouts = (getattr(vk, f"VK_IMAGE_LAYOUT_{b.old}"), getattr(vk, f"VK_IMAGE_LAYOUT_{b.new}"))
            assert any(want_layouts in layouts and not external for layouts, external in begins), b
            continue
        if b.when == "render pass ends":
            assert any(getattr(vk, f"VK_IMAGE_LAYOUT_{b.new}") in finals and want in deps for finals, deps in passes)
            continue
        layouts = ((None, None) if b.old is None else
                   (getattr(vk, f"VK_IMAGE_LAYOUT_{b.old}"), getattr(vk, f"VK_IMAGE_LAYOUT_{b.new}")))
        assert (*layouts, want[0], want[1], want[2], want[3]) in recorded, b


def test_the_diagrams_are_current(tmp_path):
    """Each diagram of vkd20/report/diagrams.py, drawn again, is the committed one (matplotlib's Agg output,
    compared by pixels with a tolerance, not by bytes): `vkd20 figures -o docs/img` if this fails."""
    from vkd20.report.diagrams import DIAGRAMS

    for name, make in DIAGRAMS.items():
        fresh = np.asarray(Image.open(make(tmp_path / name)).convert("RGB"), np.int16)
        committed = np.asarray(Image.open(ROOT / "docs" / "img" / name).convert("RGB"), np.int16)
        assert fresh.shape == committed.shape, f"{name} is out of date: run vkd20 figures -o docs/img"
        assert (np.abs(fresh - committed) > 3).any(-1).mean() < 0.01, f"{name} is out of date: run vkd20 figures"


def test_both_upload_paths_draw_the_same_texture_and_the_sidecar_says_which(monkeypatch):
    """Issue 52: glTexImage2D's counterpart that runs on lavapipe is the image written in place
    (gpu/memory.py::_upload_in_place); VKD20_UPLOAD=staging forces the staging buffer and the copy, so a
    student can step through both. The same pixels, validation clean, and the sidecar names the path."""
    from vkd20.gpu.memory import UPLOAD_ENV
    from vkd20.renderer import Renderer
    from vkd20.scene.schema import load_scene, with_overrides

    scene = with_overrides(load_scene("lab3-1-texture"), size=[64, 64], samples=1)
    got = {}
    for path in ("in place", "staging"):
        if path == "staging":
            monkeypatch.setenv(UPLOAD_ENV, "staging")
        with Renderer(validation=True) as r:
            res = r.render(scene, precision="8bit")
            assert not r.validation_messages
        assert {t["upload"] for t in res.sidecar["textures"]} == {path}
        got[path] = res.rgba8.astype(int)
    assert np.abs(got["in place"] - got["staging"]).max() <= 1


def test_the_wrong_facts_and_names_issue_52_lists_are_gone():
    from vkd20.frame import uniforms

    for wrong in ("496 bytes", "vkCmdCopyBufferToImage` per level", "targets Vulkan 1.0", "is refused),",
                  "gl_source", "GLRenderer._draw_die", "GLRenderer._read`", "all fixed at creation"):
        assert wrong not in PORTING, wrong
    assert f"the frame's {uniforms.SIZE} bytes" in PORTING
    assert "`glViewport`" in PORTING and "`vkCmdSetViewport`" in PORTING and "`vkCreateBuffer`" in PORTING
    assert "VKD20_UPLOAD=staging" in PORTING
