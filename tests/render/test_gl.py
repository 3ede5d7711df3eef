"""The OSMesa context: what it gives, and the one-line error when OSMesa is missing."""

import pytest

from render.gl import LIBRARY_ENV, OffscreenContext
from spinestudy.errors import SpineStudyError


def test_the_context_is_an_opengl_core_context_of_the_requested_size() -> None:
    with OffscreenContext(64, 32) as context:
        GL = context.GL
        major = GL.glGetIntegerv(GL.GL_MAJOR_VERSION)
        assert (int(major), int(GL.glGetIntegerv(GL.GL_MINOR_VERSION))) >= (3, 3)
        assert int(GL.glGetIntegerv(GL.GL_CONTEXT_PROFILE_MASK)) & GL.GL_CONTEXT_CORE_PROFILE_BIT
        GL.glClearColor(1.0, 0.0, 0.0, 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT)
        frame = context.read_rgb()
    assert frame.shape == (32, 64, 3)
    assert (frame == [255, 0, 0]).all()


def test_a_missing_osmesa_names_the_debian_package(monkeypatch) -> None:
    monkeypatch.setenv(LIBRARY_ENV, "/nonexistent/libOSMesa.so.8")
    with pytest.raises(SpineStudyError, match="install the Debian package libosmesa6") as caught:
        OffscreenContext(64, 64)
    assert "/nonexistent/libOSMesa.so.8 could not be loaded" in str(caught.value)


def test_another_pyopengl_platform_is_refused(monkeypatch) -> None:
    monkeypatch.setenv("PYOPENGL_PLATFORM", "egl")
    with pytest.raises(SpineStudyError, match="needs PYOPENGL_PLATFORM=osmesa, but it is set to 'egl'"):
        OffscreenContext(64, 64)


def test_a_silly_size_is_refused() -> None:
    with pytest.raises(SpineStudyError, match="out of range"):
        OffscreenContext(8, 100000)
