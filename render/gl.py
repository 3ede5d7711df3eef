"""Offscreen OpenGL through OSMesa: a core-profile context with no X server and no display.

Only this module, `render/scene.py` and `render/visibility.py` touch OpenGL; every GLSL
source is a file in `render/shaders/`, given its #version and #define preamble by
`shader_source`. OSMesa is checked before PyOpenGL is imported, because PyOpenGL only logs a missing library and fails
later with an obscure error; the user gets one line naming the Debian package.
"""

from __future__ import annotations

import ctypes
import logging
import os
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from spinestudy.errors import SpineStudyError

if TYPE_CHECKING:
    from types import ModuleType

OSMESA_PACKAGE = "libosmesa6"
# names PyOpenGL's loader tries for OSMesa, in its order; override with a file name or path
LIBRARY_ENV = "SPINESTUDY_OSMESA_LIBRARY"
DEFAULT_LIBRARIES = ("libOSMesa.so", *(f"libOSMesa.so.{n}" for n in range(9, -1, -1)))
GL_VERSION = (3, 3)
SHADERS = Path(__file__).parent / "shaders"  # every GLSL source: .vert, .frag, and .glsl parts shared by several


@cache
def _shader_text(name: str) -> str:
    return (SHADERS / name).read_text(encoding="utf-8")


def shader_source(defines: Mapping[str, object], *names: str) -> str:
    """GLSL 3.30 source: the version line, a `#define` line per entry of `defines`, then the named files
    of render/shaders/ in order. The files hold no #version line, so one preamble serves them all."""
    lines = ["#version 330 core", *(f"#define {key} {value}" for key, value in defines.items())]
    return "\n".join([*lines, *(_shader_text(name) for name in names)])


def _check_osmesa() -> None:
    """Load the OSMesa library globally, or explain which package provides it."""
    platform = os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    if platform != "osmesa":
        raise SpineStudyError(f"rendering needs PYOPENGL_PLATFORM=osmesa, but it is set to {platform!r}")
    override = os.environ.get(LIBRARY_ENV)
    names = (override,) if override else DEFAULT_LIBRARIES
    for name in names:
        try:
            ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
            return
        except OSError:
            continue
    raise SpineStudyError(
        f"offscreen rendering needs OSMesa, but {names[0] if override else 'libOSMesa.so'} could not be loaded: "
        f"install the Debian package {OSMESA_PACKAGE} (apt-get install {OSMESA_PACKAGE})"
    )


def opengl() -> tuple[ModuleType, ModuleType]:
    """The PyOpenGL `GL` and `osmesa` modules, imported once OSMesa is known to load."""
    _check_osmesa()
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # it announces optional accelerators at INFO
    from OpenGL import GL, osmesa

    return GL, osmesa


class OffscreenContext:
    """An OpenGL core context drawing into a host-memory RGBA buffer of a fixed size."""

    def __init__(self, width: int, height: int) -> None:
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise SpineStudyError(f"image size {width}x{height} is out of range: use 16..4096 pixels per side")
        self.GL, osmesa = opengl()
        from OpenGL import arrays

        self.width, self.height = width, height
        attributes = arrays.GLintArray.asArray(
            [
                osmesa.OSMESA_FORMAT,
                osmesa.OSMESA_RGBA,
                osmesa.OSMESA_DEPTH_BITS,
                24,
                osmesa.OSMESA_PROFILE,
                osmesa.OSMESA_CORE_PROFILE,
                osmesa.OSMESA_CONTEXT_MAJOR_VERSION,
                GL_VERSION[0],
                osmesa.OSMESA_CONTEXT_MINOR_VERSION,
                GL_VERSION[1],
                0,
            ]
        )
        self._osmesa = osmesa
        self._context = osmesa.OSMesaCreateContextAttribs(attributes, None)
        if not self._context:
            raise SpineStudyError(
                f"OSMesa could not create an OpenGL {GL_VERSION[0]}.{GL_VERSION[1]} core context; "
                f"the Mesa in {OSMESA_PACKAGE} is too old"
            )
        self._buffer = np.zeros((height, width, 4), dtype=np.uint8)
        self.make_current()

    def make_current(self) -> None:
        if not self._osmesa.OSMesaMakeCurrent(
            self._context, self._buffer, self.GL.GL_UNSIGNED_BYTE, self.width, self.height
        ):
            raise SpineStudyError("OSMesa could not make its rendering context current")
        self._osmesa.OSMesaPixelStore(self._osmesa.OSMESA_Y_UP, 0)  # rows top first, as images are

    def read_rgb(self) -> np.ndarray:
        """The default framebuffer as (height, width, 3) uint8, top row first (a new array)."""
        self.GL.glFinish()
        return cv2.cvtColor(self._buffer, cv2.COLOR_RGBA2RGB)  # SIMD: a tenth of numpy's strided copy

    def free(self) -> None:
        if self._context:
            self._osmesa.OSMesaDestroyContext(self._context)
            self._context = None

    def __enter__(self) -> OffscreenContext:
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()


def compile_program(GL: ModuleType, vertex_src: str, fragment_src: str) -> int:
    """Link a shader program; a compile error is a bug in our shaders, so it keeps the GL log."""
    shaders = []
    for kind, source in ((GL.GL_VERTEX_SHADER, vertex_src), (GL.GL_FRAGMENT_SHADER, fragment_src)):
        shader = GL.glCreateShader(kind)
        GL.glShaderSource(shader, source)
        GL.glCompileShader(shader)
        if not GL.glGetShaderiv(shader, GL.GL_COMPILE_STATUS):
            raise RuntimeError(f"shader compile failed: {GL.glGetShaderInfoLog(shader).decode()}")
        shaders.append(shader)
    program = GL.glCreateProgram()
    for shader in shaders:
        GL.glAttachShader(program, shader)
    GL.glLinkProgram(program)
    if not GL.glGetProgramiv(program, GL.GL_LINK_STATUS):
        raise RuntimeError(f"shader link failed: {GL.glGetProgramInfoLog(program).decode()}")
    for shader in shaders:
        GL.glDeleteShader(shader)
    return program


def vertex_array(
    GL: ModuleType, data: np.ndarray, layout: tuple[tuple[int, int], ...], indices: np.ndarray | None = None
) -> int:
    """A VAO over one interleaved float32 VBO (and a uint32 index buffer);
    layout lists (attribute location, components)."""
    data = np.ascontiguousarray(data, dtype=np.float32)
    vao = GL.glGenVertexArrays(1)
    GL.glBindVertexArray(vao)
    vbo = GL.glGenBuffers(1)
    GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
    GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_STATIC_DRAW)
    stride = data.shape[1] * 4
    offset = 0
    for location, components in layout:
        GL.glEnableVertexAttribArray(location)
        GL.glVertexAttribPointer(location, components, GL.GL_FLOAT, False, stride, ctypes.c_void_p(offset))
        offset += components * 4
    if indices is not None:
        indices = np.ascontiguousarray(indices, dtype=np.uint32)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, GL.glGenBuffers(1))
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, indices.nbytes, indices, GL.GL_STATIC_DRAW)
    GL.glBindVertexArray(0)
    return vao


def colour_depth_framebuffer(GL: ModuleType, width: int, height: int) -> tuple[int, int]:
    """A framebuffer of an RGBA8 colour texture (for a shader to read) and a 24-bit depth renderbuffer:
    (framebuffer, texture)."""
    fbo = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
    texture = GL.glGenTextures(1)
    GL.glBindTexture(GL.GL_TEXTURE_2D, texture)
    GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA8, width, height, 0, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, None)
    for key in (GL.GL_TEXTURE_MIN_FILTER, GL.GL_TEXTURE_MAG_FILTER):
        GL.glTexParameteri(GL.GL_TEXTURE_2D, key, GL.GL_NEAREST)
    GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_TEXTURE_2D, texture, 0)
    depth = GL.glGenRenderbuffers(1)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth)
    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, width, height)
    GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth)
    if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
        raise SpineStudyError(f"OSMesa cannot create a {width}x{height} framebuffer")
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
    return fbo, texture
