"""The scene a participant sees: the robot on a checkered ground under a gradient sky.

Per frame: the robot's depth from the sun into a shadow map; the ground and
the sky at one sample per pixel; then the robot's window (its projected link
bounding boxes) again, robot and background, supersampled 2x2 and filtered
down into the image, so the robot's silhouette is anti-aliased at a fraction
of the cost of supersampling the whole frame. Blinn-Phong lighting with
filtered shadows; the GLSL lives in `render/shaders/`. The robot is one static
indexed vertex buffer in link frames; a frame uploads only the link matrices.
"""

from __future__ import annotations

import numpy as np

from render.camera import look_at
from render.framing import link_corners, robot_window
from render.gl import OffscreenContext, colour_depth_framebuffer, compile_program, shader_source, vertex_array
from render.meshes import RobotLook, robot_geometry
from sim.model import RobotModel

SUN_DIRECTION = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])  # towards the sun
SHADOW_HALF_SIZE_M = 0.4  # the sun's orthographic view around the robot: its body, legs and a fall
SHADOW_MAP_SIZE = 256  # 3.1 mm texels: the 4x4-texel tent makes a soft sun shadow of it; 512 cost 2.4 % more
GROUND_HALF_SIZE_M = 40.0
CHECKER_M = 0.25
HORIZON = np.array([0.72, 0.80, 0.88])
LAYOUT = ((0, 3), (1, 3), (2, 3), (3, 2), (4, 1))  # position, normal, colour, (specular, shininess), link
SUPERSAMPLE = 2  # per side: 4 samples per pixel in the robot's window
UNIFORMS = (
    "u_links", "u_model", "u_view_projection", "u_light_view_projection", "u_shadow", "u_sun", "u_eye",
    "u_horizon", "u_inverse_view_projection",
)  # fmt: skip


def _orthographic(half: float, near: float, far: float) -> np.ndarray:
    return np.array(
        [
            [1.0 / half, 0.0, 0.0, 0.0],
            [0.0, 1.0 / half, 0.0, 0.0],
            [0.0, 0.0, -2.0 / (far - near), -(far + near) / (far - near)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _square(half_size: float) -> np.ndarray:
    """A square on z = 0, two counter-clockwise triangles seen from above."""
    h = half_size
    return np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=float)


def shadow_footprint(light_view: np.ndarray, half_size: float) -> np.ndarray:
    """4x4 that maps the unit square on z = 0 onto the ground the shadow map covers.

    The map's square (light x, y within half_size) swept along the sun direction
    meets the ground in a parallelogram; outside it nothing can be in shadow.
    """

    def onto_ground(vector: np.ndarray) -> np.ndarray:
        return vector - vector[2] / SUN_DIRECTION[2] * SUN_DIRECTION

    light_eye = -light_view[:3, :3].T @ light_view[:3, 3]
    footprint = np.eye(4)
    footprint[:3, 0] = half_size * onto_ground(light_view[0, :3])
    footprint[:3, 1] = half_size * onto_ground(light_view[1, :3])
    footprint[:3, 3] = onto_ground(light_eye)
    return footprint


class SceneRenderer:
    """Draws the robot of one model at given link poses; owns its OSMesa context.

    `supersample` is the anti-aliasing factor per side (1 turns it off).
    """

    def __init__(
        self, model: RobotModel, width: int, height: int, look: RobotLook = "meshes", supersample: int = SUPERSAMPLE
    ) -> None:
        self.context = OffscreenContext(width, height)
        self.width, self.height, self.supersample = width, height, supersample
        GL = self.GL = self.context.GL
        geometry = robot_geometry(model, look)
        self.link_names, self.triangles = geometry.link_names, geometry.triangles
        self.boxes = link_corners(geometry)
        self.root_index = self.link_names.index(model.root)
        defines = {"MAX_LINKS": len(self.link_names), "SHADOW_MAP_SIZE": SHADOW_MAP_SIZE, "CHECKER_M": CHECKER_M}
        self.robot = compile_program(
            GL, shader_source(defines, "lighting.glsl", "robot.vert"), shader_source({}, "robot.frag")
        )
        self.patch, self.ground = (
            compile_program(
                GL,
                shader_source({}, "ground.vert"),
                shader_source({**defines, "SHADOWED": shadowed}, "lighting.glsl", "ground.frag"),
            )
            for shadowed in (1, 0)
        )
        self.depth = compile_program(GL, shader_source(defines, "depth.vert"), shader_source({}, "depth.frag"))
        self.sky = compile_program(GL, shader_source({}, "sky.vert"), shader_source({}, "sky.frag"))
        self.robot_vao = vertex_array(GL, geometry.vertices, LAYOUT, geometry.indices)
        self.robot_count = len(geometry.indices)
        caster = geometry.shadow_caster or geometry
        self.caster_vao = vertex_array(GL, caster.vertices, LAYOUT, caster.indices)
        self.caster_count = len(caster.indices)
        self.ground_vao = vertex_array(GL, _square(GROUND_HALF_SIZE_M), ((0, 3),))
        self.patch_vao = vertex_array(GL, _square(1.0), ((0, 3),))
        self.empty_vao = GL.glGenVertexArrays(1)
        self._uniforms = {
            (program, name): GL.glGetUniformLocation(program, name)
            for program in (self.robot, self.patch, self.ground, self.depth, self.sky)
            for name in UNIFORMS
        }
        self._make_shadow_map()
        self.target = colour_depth_framebuffer(GL, width * supersample, height * supersample) if supersample > 1 else 0
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LEQUAL)
        GL.glEnable(GL.GL_CULL_FACE)  # the robot's triangles all face out; the ground and sky face the eye

    def _make_shadow_map(self) -> None:
        GL = self.GL
        self.shadow_texture = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        GL.glTexImage2D(
            GL.GL_TEXTURE_2D, 0, GL.GL_DEPTH_COMPONENT24, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE, 0,
            GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, None,
        )  # fmt: skip
        for key, value in (
            (GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR),
            (GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR),
            (GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE),
            (GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE),
            (GL.GL_TEXTURE_COMPARE_MODE, GL.GL_COMPARE_REF_TO_TEXTURE),
            (GL.GL_TEXTURE_COMPARE_FUNC, GL.GL_LEQUAL),
        ):
            GL.glTexParameteri(GL.GL_TEXTURE_2D, key, value)
        self.shadow_fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.shadow_fbo)
        GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_TEXTURE_2D, self.shadow_texture, 0)
        GL.glDrawBuffer(GL.GL_NONE)
        GL.glReadBuffer(GL.GL_NONE)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError("the shadow-map framebuffer is incomplete")
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)

    def _matrix(self, program: int, name: str, matrix: np.ndarray) -> None:
        array = np.ascontiguousarray(matrix, dtype=np.float32)
        count = 1 if array.ndim == 2 else len(array)
        self.GL.glUniformMatrix4fv(self._uniforms[program, name], count, True, array)

    def _vector(self, program: int, name: str, vector: np.ndarray) -> None:
        self.GL.glUniform3f(self._uniforms[program, name], *(float(v) for v in vector))

    def draw(self, link_poses: np.ndarray, eye: np.ndarray, view: np.ndarray, projection: np.ndarray) -> np.ndarray:
        """One frame, (height, width, 3) uint8 RGB top row first; link_poses is (links, 4, 4) world.

        The ground and sky need only one sample per pixel: the checkers are
        filtered in the shader and the horizon is fogged. In the robot's window
        the background is copied up to `supersample` times the resolution per
        side (with the ground's depth, so that it still hides what is below it),
        the robot is drawn over it, and the window is filtered back down (a
        linear blit to exactly half size is the mean of each 2x2 block), so the
        background round the robot is exactly that of the rest of the frame.
        """
        GL = self.GL
        self.context.make_current()  # another renderer in this process may have taken over
        centre = link_poses[self.root_index, :3, 3]
        light_view = look_at(centre + 2.0 * SUN_DIRECTION, centre)
        light_view_projection = _orthographic(SHADOW_HALF_SIZE_M, 0.5, 3.5) @ light_view
        view_projection = projection @ view
        self._shadow_pass(link_poses, light_view_projection)
        self._set_uniforms(link_poses, view_projection, light_view, light_view_projection, eye)

        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glViewport(0, 0, self.width, self.height)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
        self._draw_scene(robot=not self.target)
        window = robot_window(view_projection, link_poses, self.boxes, self.width, self.height) if self.target else None
        if window is not None:
            k = self.supersample
            left, bottom, right, top = window
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, 0)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self.target)
            GL.glBlitFramebuffer(
                left,
                bottom,
                right,
                top,
                k * left,
                k * bottom,
                k * right,
                k * top,
                GL.GL_COLOR_BUFFER_BIT,
                GL.GL_NEAREST,
            )
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.target)
            GL.glViewport(0, 0, self.width * k, self.height * k)
            GL.glEnable(GL.GL_SCISSOR_TEST)
            GL.glScissor(k * left, k * bottom, k * (right - left), k * (top - bottom))
            GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
            self._draw_ground_depth()
            self._draw_robot()
            GL.glDisable(GL.GL_SCISSOR_TEST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.target)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, 0)
            GL.glBlitFramebuffer(
                k * left, k * bottom, k * right, k * top, left, bottom, right, top, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR
            )
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        return self.context.read_rgb()

    def _shadow_pass(self, link_poses: np.ndarray, light_view_projection: np.ndarray) -> None:
        GL = self.GL
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.shadow_fbo)
        GL.glViewport(0, 0, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(self.depth)
        self._matrix(self.depth, "u_links", link_poses)
        self._matrix(self.depth, "u_light_view_projection", light_view_projection)
        GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
        GL.glPolygonOffset(1.5, 2.0)
        GL.glBindVertexArray(self.caster_vao)
        GL.glDrawElements(GL.GL_TRIANGLES, self.caster_count, GL.GL_UNSIGNED_INT, None)
        GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)

    def _set_uniforms(
        self,
        link_poses: np.ndarray,
        view_projection: np.ndarray,
        light_view: np.ndarray,
        light_view_projection: np.ndarray,
        eye: np.ndarray,
    ) -> None:
        GL = self.GL
        GL.glUseProgram(self.robot)
        self._matrix(self.robot, "u_links", link_poses)
        GL.glUseProgram(self.patch)
        self._matrix(self.patch, "u_model", shadow_footprint(light_view, SHADOW_HALF_SIZE_M))
        GL.glUseProgram(self.ground)
        self._matrix(self.ground, "u_model", np.eye(4))
        for program in (self.robot, self.patch, self.ground):
            self.GL.glUseProgram(program)
            self._matrix(program, "u_view_projection", view_projection)
            self._matrix(program, "u_light_view_projection", light_view_projection)
            self._vector(program, "u_sun", SUN_DIRECTION)
            self._vector(program, "u_eye", eye)
            self._vector(program, "u_horizon", HORIZON)
            self.GL.glUniform1i(self._uniforms[program, "u_shadow"], 0)
        self.GL.glUseProgram(self.sky)
        self._matrix(self.sky, "u_inverse_view_projection", np.linalg.inv(view_projection))
        self._vector(self.sky, "u_eye", eye)
        self._vector(self.sky, "u_horizon", HORIZON)

    def _draw_scene(self, robot: bool) -> None:
        """Front to back so that early depth tests skip covered pixels: the robot (if asked), the
        shadowed patch of ground, the rest of the ground pushed just behind it, the sky at the far plane."""
        GL = self.GL
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        if robot:
            self._draw_robot()
        for program, vao in ((self.patch, self.patch_vao), (self.ground, self.ground_vao)):
            if program == self.ground:
                GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
                GL.glPolygonOffset(1.0, 4.0)
            GL.glUseProgram(program)
            GL.glBindVertexArray(vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, 6)
        GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)
        GL.glUseProgram(self.sky)
        GL.glBindVertexArray(self.empty_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)

    def _draw_robot(self) -> None:
        GL = self.GL
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        GL.glUseProgram(self.robot)
        GL.glBindVertexArray(self.robot_vao)
        GL.glDrawElements(GL.GL_TRIANGLES, self.robot_count, GL.GL_UNSIGNED_INT, None)

    def _draw_ground_depth(self) -> None:
        GL = self.GL
        GL.glColorMask(False, False, False, False)
        GL.glUseProgram(self.ground)
        GL.glBindVertexArray(self.ground_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 6)
        GL.glColorMask(True, True, True, True)

    def free(self) -> None:
        self.context.free()
