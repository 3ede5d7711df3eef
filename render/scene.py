"""The scene a participant sees: the robot on a checkered ground under a gradient sky.

Per frame: the robot's depth from the sun into a shadow map; the ground and
the sky at one sample per pixel; then the robot's window (its projected link
bounding boxes) again, robot and background, supersampled 2x2 and filtered
down into the image, so the robot's silhouette is anti-aliased at a fraction
of the cost of supersampling the whole frame. Blinn-Phong lighting with
filtered shadows; the GLSL lives in `render/shaders/`. The robot is one static
indexed vertex buffer in link frames; a frame uploads the link matrices, its view
and the sun's projections and the eye once for every program (a uniform block,
`shaders/frame.glsl`), and the indices of the triangles that may face each pass.
"""

from __future__ import annotations

import math

import numpy as np

from render.camera import look_at
from render.facing import facing_direction, facing_point, triangle_planes
from render.framing import LinkBoxes, link_corners, robot_window
from render.gl import OffscreenContext, colour_depth_framebuffer, compile_program, shader_source, vertex_array
from render.meshes import RobotLook, robot_geometry
from sim.control.model import RobotModel

SUN_DIRECTION = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])  # towards the sun
SHADOW_HALF_SIZE_M = 0.4  # the sun's orthographic view around the robot: its body, legs and a fall
SHADOW_MAP_SIZE = 256  # 3.1 mm texels: the 4x4-texel tent makes a soft sun shadow of it; 512 cost 2.4 % more
# the shadowed patch of ground reaches this far (texels) beyond the casters' outline in the map: the tent
# filter reads 1.5 texels round a point, and a texel is covered when its centre is
SHADOW_PAD_TEXELS = 3
GROUND_HALF_SIZE_M = 40.0
CHECKER_M = 0.25
HORIZON = np.array([0.72, 0.80, 0.88])
FOG_START_M, FOG_END_M = 6.0, 30.0  # the ground fades into the horizon colour between these distances from the eye
SPLIT_VERTICES = 12  # a square cut in two convex pieces: 4 + 2 corners, 4 triangles
LAYOUT = ((0, 3), (1, 3), (2, 3), (3, 2), (4, 1))  # position, normal, colour, (specular, shininess), link
SUPERSAMPLE = 2  # per side: 4 samples per pixel in the robot's window
UNIFORMS = ("u_model", "u_shadow", "u_sun", "u_horizon", "u_samples")  # the rest are in frame.glsl's block
FRAME_BINDING = 0  # the uniform buffer binding point of frame.glsl's block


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


def shadow_footprint(light_view: np.ndarray, rectangle: np.ndarray) -> np.ndarray:
    """4x4 that maps the unit square on z = 0 onto the ground that a rectangle of the shadow map covers.

    `rectangle` is (x0, y0, x1, y1) in the light's view. That rectangle swept
    along the sun direction meets the ground in a parallelogram; outside it
    nothing can be in shadow.
    """

    def onto_ground(vector: np.ndarray) -> np.ndarray:
        return vector - vector[2] / SUN_DIRECTION[2] * SUN_DIRECTION

    light_eye = -light_view[:3, :3].T @ light_view[:3, 3]
    (x0, y0), (x1, y1) = rectangle[:2], rectangle[2:]
    right, up = onto_ground(light_view[0, :3]), onto_ground(light_view[1, :3])
    footprint = np.eye(4)
    footprint[:3, 0] = (x1 - x0) / 2.0 * right
    footprint[:3, 1] = (y1 - y0) / 2.0 * up
    footprint[:3, 3] = onto_ground(light_eye) + (x0 + x1) / 2.0 * right + (y0 + y1) / 2.0 * up
    return footprint


def caster_rectangle(light_view: np.ndarray, link_poses: np.ndarray, casters: LinkBoxes) -> np.ndarray:
    """(x0, y0, x1, y1): where the shadow casters' link boxes lie in the light's view, padded for the
    shadow filter and clamped to the shadow map; the ground outside it is in full sun."""
    poses = link_poses[casters.links]
    world = np.einsum("kij,kcj->kci", poses[:, :3, :3], casters.corners) + poses[:, None, :3, 3]
    light = world.reshape(-1, 3) @ light_view[:2, :3].T + light_view[:2, 3]
    pad = SHADOW_PAD_TEXELS * 2.0 * SHADOW_HALF_SIZE_M / SHADOW_MAP_SIZE
    low = np.maximum(light.min(axis=0) - pad, -SHADOW_HALF_SIZE_M)
    high = np.minimum(light.max(axis=0) + pad, SHADOW_HALF_SIZE_M)
    return np.concatenate([low, np.maximum(high, low + pad)])


_VIEW_CORNERS = np.array([[x, y, 1.0, 1.0] for x in (-1.0, 1.0) for y in (-1.0, 1.0)])  # far plane, NDC
_SIGNS = _VIEW_CORNERS[:, :2]


def ground_corners(inverse_view_projection: np.ndarray, eye: np.ndarray) -> np.ndarray | None:
    """(4, 3): where the rays through the view's corners (bottom left, top left, bottom right, top right)
    meet the ground; None unless the ground fills the view, and then the sky must be drawn.

    The ground fills it when the eye is above the ground and the ray through
    every corner of the view meets the ground square before the far plane: the
    corners' ground points bound a convex patch of the square, and every other
    ray meets it.
    """
    corners = _VIEW_CORNERS @ inverse_view_projection.T
    far = corners[:, :3] / corners[:, 3:]
    if eye[2] <= 0.0 or np.any(far[:, 2] >= 0.0):
        return None
    ground = eye + (far - eye) * (eye[2] / (eye[2] - far[:, 2]))[:, None]
    return ground if np.all(np.abs(ground[:, :2]) < GROUND_HALF_SIZE_M) else None


def _fan(polygon: list[tuple[float, float]]) -> np.ndarray:
    """(3 (n - 2), 3) triangles on the ground of a convex polygon's (x, y) corners, its winding kept."""
    if len(polygon) < 3:
        return np.zeros((0, 3))
    return np.array([(*polygon[j], 0.0) for i in range(1, len(polygon) - 1) for j in (0, i, i + 1)])


_SQUARE = [(x * GROUND_HALF_SIZE_M, y * GROUND_HALF_SIZE_M) for x, y in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def ground_split(ground: np.ndarray | None, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ground square as (near, far) triangles (k, 3), either possibly empty: all of the near piece
    that is in view is nearer than the fog's start, so it is drawn without the fog.

    The visible ground is the convex quadrilateral of the view's corners on the
    ground (`ground_corners`; None if the ground does not fill the view). Along
    each of its two sides the point at the fog's start is found, and the square
    is cut along the line through the two: the visible part of the near piece is
    the quadrilateral of those points and the bottom corners, all within the
    fog's start, and distance is convex. The two pieces share the cut's vertices
    exactly, so together they cover each pixel once.
    """
    reach = np.linalg.norm(ground - eye, axis=1) if ground is not None else np.full(4, np.inf)
    if reach.max() <= FOG_START_M:
        return _fan(_SQUARE), _fan([])
    if ground is None or max(reach[0], reach[2]) > FOG_START_M:
        return _fan([]), _fan(_SQUARE)
    cut = []
    for bottom, top in ((ground[0], ground[1]), (ground[2], ground[3])):
        d, v = bottom - eye, top - bottom
        a, b, c = float(v @ v), float(2.0 * d @ v), float(d @ d) - FOG_START_M**2  # |d + s v| = start, c <= 0
        s = min(1.0, (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a))
        cut.append((float(bottom[0] + s * v[0]), float(bottom[1] + s * v[1])))
    (x0, y0), (x1, y1) = cut
    dx, dy = x1 - x0, y1 - y0
    middle = 0.5 * (ground[0] + ground[2])  # of the bottom edge: on the near side
    if dx * (middle[1] - y0) - dy * (middle[0] - x0) < 0.0:
        x0, y0, dx, dy = x1, y1, -dx, -dy
    near: list[tuple[float, float]] = []
    far: list[tuple[float, float]] = []
    for i, (px, py) in enumerate(_SQUARE):
        qx, qy = _SQUARE[(i + 1) % 4]
        s0, s1 = dx * (py - y0) - dy * (px - x0), dx * (qy - y0) - dy * (qx - x0)  # > 0 on the near side
        (near if s0 > 0.0 else far).append((px, py))
        if (s0 > 0.0) != (s1 > 0.0):
            t = s0 / (s0 - s1)
            near.append((px + t * (qx - px), py + t * (qy - py)))
            far.append(near[-1])
    return _fan(near), _fan(far)


def patch_reach_m(footprint: np.ndarray, eye: np.ndarray) -> float:
    """How far from the eye the farthest corner of the shadowed patch (`shadow_footprint`) is."""
    corners = footprint[:3, 3] - eye + _SIGNS @ footprint[:3, :2].T
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", corners, corners))))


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
        caster = geometry.shadow_caster or geometry
        self.caster_boxes = link_corners(caster)
        self.robot_planes, self.caster_planes = triangle_planes(geometry), triangle_planes(caster)
        self.root_index = self.link_names.index(model.root)
        self._light_view = look_at(2.0 * SUN_DIRECTION, np.zeros(3))  # the sun's view of the origin
        self._light_projection = _orthographic(SHADOW_HALF_SIZE_M, 0.5, 3.5)
        defines = {
            "MAX_LINKS": len(self.link_names),
            "SHADOW_MAP_SIZE": SHADOW_MAP_SIZE,
            "CHECKER_M": CHECKER_M,
            "FOG_START_M": FOG_START_M,
            "FOG_END_M": FOG_END_M,
        }
        self.robot = compile_program(
            GL, shader_source(defines, "frame.glsl", "lighting.glsl", "robot.vert"), shader_source({}, "robot.frag")
        )
        # the ground's programs by (shadowed, fogged): a draw whose ground is all nearer than the fog skips it
        self.grounds = {
            (shadowed, fogged): compile_program(
                GL,
                shader_source(defines, "frame.glsl", "ground.vert"),
                shader_source(
                    {**defines, "SHADOWED": shadowed, "FOGGED": fogged}, "frame.glsl", "lighting.glsl", "ground.frag"
                ),
            )
            for shadowed in (1, 0)
            for fogged in (1, 0)
        }
        self.patch = self.grounds[1, 1]  # this frame's (`_set_uniforms`)
        self.depth = compile_program(
            GL, shader_source(defines, "frame.glsl", "depth.vert"), shader_source({}, "depth.frag")
        )
        self.ground_depth = compile_program(
            GL, shader_source(defines, "frame.glsl", "ground.vert"), shader_source({}, "clear.frag")
        )
        self.sky = compile_program(GL, shader_source(defines, "frame.glsl", "sky.vert"), shader_source({}, "sky.frag"))
        self.resolve = compile_program(
            GL, shader_source({}, "resolve.vert"), shader_source({"SUPERSAMPLE": supersample}, "resolve.frag")
        )
        self.robot_vao = vertex_array(GL, geometry.vertices, LAYOUT, geometry.indices)
        self.robot_count = len(geometry.indices)  # of the triangles that may face the eye (`_upload_facing`)
        self.caster_vao = vertex_array(GL, caster.vertices, LAYOUT, caster.indices)
        self.ground_vao = vertex_array(GL, _square(GROUND_HALF_SIZE_M), ((0, 3),))
        # the ground cut into its near and far pieces (`ground_split`), rewritten per frame
        self.split_vao = vertex_array(GL, np.zeros((SPLIT_VERTICES, 3)), ((0, 3),))
        self.split_vbo = int(GL.glGetIntegerv(GL.GL_ARRAY_BUFFER_BINDING))
        self.near_count = 0  # of this frame's vertices in the split VAO, near piece first
        self.far_count = 0
        self.patch_vao = vertex_array(GL, _square(1.0), ((0, 3),))
        self.empty_vao = GL.glGenVertexArrays(1)
        self._uniforms = {
            (program, name): GL.glGetUniformLocation(program, name)
            for program in (self.robot, *self.grounds.values(), self.ground_depth, self.depth, self.sky, self.resolve)
            for name in UNIFORMS
        }
        self._make_frame_block()
        self._make_shadow_map()
        self.target, samples = (
            colour_depth_framebuffer(GL, width * supersample, height * supersample) if supersample > 1 else (0, 0)
        )
        GL.glActiveTexture(GL.GL_TEXTURE1)  # unit 1: the window's samples; unit 0: the shadow map
        GL.glBindTexture(GL.GL_TEXTURE_2D, samples)
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        self._set_constants()
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LEQUAL)
        GL.glEnable(GL.GL_CULL_FACE)  # the robot's triangles all face out; the ground and sky face the eye
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)  # the window's samples start transparent (see `draw`)
        GL.glBlendFunc(GL.GL_ONE, GL.GL_ONE_MINUS_SRC_ALPHA)

    def _set_constants(self) -> None:
        """The uniforms that no frame changes, set once: a PyOpenGL call costs microseconds."""
        GL = self.GL
        for program in (self.robot, *self.grounds.values(), self.sky):
            GL.glUseProgram(program)
            self._vector(program, "u_horizon", HORIZON)
            if program != self.sky:
                self._vector(program, "u_sun", SUN_DIRECTION)
                GL.glUniform1i(self._uniforms[program, "u_shadow"], 0)
        for program in (self.grounds[0, 1], self.grounds[0, 0], self.ground_depth):
            GL.glUseProgram(program)
            self._matrix(program, "u_model", np.eye(4))
        GL.glUseProgram(self.resolve)
        GL.glUniform1i(self._uniforms[self.resolve, "u_samples"], 1)

    def _make_frame_block(self) -> None:
        """The uniform buffer of frame.glsl's block, bound to every program that has the block: a frame then
        sets its shared uniforms with one upload instead of a PyOpenGL call per program and uniform."""
        GL = self.GL
        links = len(self.link_names)
        self._frame = np.zeros(16 * links + 3 * 16 + 4, dtype=np.float32)  # std140: mat4 rows, vec3 in 16 bytes
        self._frame_links = self._frame[: 16 * links].reshape(links, 4, 4)
        self._frame_matrices = self._frame[16 * links : 16 * links + 48].reshape(3, 4, 4)
        self._frame_eye = self._frame[16 * links + 48 : 16 * links + 51]
        self.frame_ubo = GL.glGenBuffers(1)
        GL.glBindBuffer(GL.GL_UNIFORM_BUFFER, self.frame_ubo)
        GL.glBufferData(GL.GL_UNIFORM_BUFFER, self._frame.nbytes, None, GL.GL_DYNAMIC_DRAW)
        GL.glBindBufferBase(GL.GL_UNIFORM_BUFFER, FRAME_BINDING, self.frame_ubo)
        for program in (self.robot, *self.grounds.values(), self.ground_depth, self.depth, self.sky):
            GL.glUniformBlockBinding(program, GL.glGetUniformBlockIndex(program, "Frame"), FRAME_BINDING)

    def _upload_frame(
        self,
        link_poses: np.ndarray,
        view_projection: np.ndarray,
        light_view_projection: np.ndarray,
        inverse_view_projection: np.ndarray,
        eye: np.ndarray,
    ) -> None:
        """This frame's block (frame.glsl), once for every program."""
        self._frame_links[:] = link_poses
        self._frame_matrices[0] = view_projection
        self._frame_matrices[1] = light_view_projection
        self._frame_matrices[2] = inverse_view_projection
        self._frame_eye[:] = eye
        self.GL.glBindBuffer(self.GL.GL_UNIFORM_BUFFER, self.frame_ubo)
        self.GL.glBufferSubData(self.GL.GL_UNIFORM_BUFFER, 0, self._frame.nbytes, self._frame)

    def _make_shadow_map(self) -> None:
        GL = self.GL
        self.shadow_texture = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.shadow_texture)
        GL.glTexImage2D(
            GL.GL_TEXTURE_2D,
            0,
            GL.GL_DEPTH_COMPONENT24,
            SHADOW_MAP_SIZE,
            SHADOW_MAP_SIZE,
            0,
            GL.GL_DEPTH_COMPONENT,
            GL.GL_FLOAT,
            None,
        )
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
        the robot is drawn again at `supersample` times the resolution per side
        over transparent samples (with the ground's depth, so that it still
        hides what is below it), and each block of samples is averaged and
        blended over the frame: coverage-weighted robot over the very background
        of the rest of the frame, so the window has no seam.
        """
        GL = self.GL
        self.context.make_current()  # another renderer in this process may have taken over
        light_view = self._light_view.copy()  # the sun's view 2 m from the robot's root: only its origin moves
        light_view[:3, 3] -= self._light_view[:3, :3] @ link_poses[self.root_index, :3, 3]
        light_view_projection = self._light_projection @ light_view
        view_projection = projection @ view
        inverse_view_projection = np.linalg.inv(view_projection)
        self._upload_frame(link_poses, view_projection, light_view_projection, inverse_view_projection, eye)
        self._shadow_pass(link_poses)
        self.robot_count = self._upload_facing(self.robot_vao, facing_point(self.robot_planes, link_poses, eye))
        self._set_uniforms(link_poses, light_view, eye)

        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glViewport(0, 0, self.width, self.height)
        ground = ground_corners(inverse_view_projection, eye)
        self._upload_split(*ground_split(ground, eye))
        sky = ground is None
        if self.target and not sky:
            self._draw_ground_flat()
        else:
            GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
            self._draw_scene(robot=not self.target, sky=sky)
        window = robot_window(view_projection, link_poses, self.boxes, self.width, self.height) if self.target else None
        if window is not None:
            k = self.supersample
            left, bottom, right, top = window
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.target)
            GL.glViewport(0, 0, self.width * k, self.height * k)
            GL.glEnable(GL.GL_SCISSOR_TEST)
            GL.glScissor(k * left, k * bottom, k * (right - left), k * (top - bottom))
            if sky:  # else the ground covers every sample and `_draw_ground_depth` sets them all
                GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
            self._draw_ground_depth()
            self._draw_robot()
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
            GL.glViewport(0, 0, self.width, self.height)
            GL.glScissor(left, bottom, right - left, top - bottom)
            GL.glDisable(GL.GL_DEPTH_TEST)
            GL.glEnable(GL.GL_BLEND)
            GL.glUseProgram(self.resolve)
            GL.glBindVertexArray(self.empty_vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)
            GL.glDisable(GL.GL_BLEND)
            GL.glEnable(GL.GL_DEPTH_TEST)
            GL.glDisable(GL.GL_SCISSOR_TEST)
        return self.context.read_rgb()

    def _shadow_pass(self, link_poses: np.ndarray) -> None:
        GL = self.GL
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.shadow_fbo)
        GL.glViewport(0, 0, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE)
        GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(self.depth)
        GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
        GL.glPolygonOffset(1.5, 2.0)
        count = self._upload_facing(self.caster_vao, facing_direction(self.caster_planes, link_poses, SUN_DIRECTION))
        GL.glDrawElements(GL.GL_TRIANGLES, count, GL.GL_UNSIGNED_INT, None)
        GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)

    def _upload_facing(self, vao: int, corners: np.ndarray) -> int:
        """Bind the VAO and put the corners of the triangles that may face this pass's eye at the start of its
        index buffer (render/facing.py): llvmpipe then neither shades nor sets up the others. The count."""
        GL = self.GL
        GL.glBindVertexArray(vao)
        GL.glBufferSubData(GL.GL_ELEMENT_ARRAY_BUFFER, 0, corners.nbytes, corners)
        return len(corners)

    def _set_uniforms(self, link_poses: np.ndarray, light_view: np.ndarray, eye: np.ndarray) -> None:
        """This frame's uniforms outside the frame block: the shadowed patch, and its choice of program
        (fogged only if some of the patch is as far as the fog starts)."""
        footprint = shadow_footprint(light_view, caster_rectangle(light_view, link_poses, self.caster_boxes))
        self.patch = self.grounds[1, int(patch_reach_m(footprint, eye) > FOG_START_M)]
        self.GL.glUseProgram(self.patch)
        self._matrix(self.patch, "u_model", footprint)

    def _draw_scene(self, robot: bool, sky: bool) -> None:
        """Front to back so that early depth tests skip covered pixels: the robot (if asked), the
        shadowed patch of ground, the rest of the ground pushed just behind it, the sky at the far plane
        (if any of it shows)."""
        GL = self.GL
        if robot:
            self._draw_robot()
        GL.glUseProgram(self.patch)
        GL.glBindVertexArray(self.patch_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 6)
        GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
        GL.glPolygonOffset(1.0, 4.0)
        self._draw_ground()
        GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)
        if sky:
            GL.glUseProgram(self.sky)
            GL.glBindVertexArray(self.empty_vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, 3)

    def _draw_ground_flat(self) -> None:
        """The ground alone without a depth buffer, when nothing else is in this pass: the whole ground,
        then its shadowed patch over it."""
        GL = self.GL
        GL.glDisable(GL.GL_DEPTH_TEST)
        self._draw_ground()
        GL.glUseProgram(self.patch)
        GL.glBindVertexArray(self.patch_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 6)
        GL.glEnable(GL.GL_DEPTH_TEST)

    def _upload_split(self, near: np.ndarray, far: np.ndarray) -> None:
        """This frame's near and far pieces of the ground into the split VAO's buffer."""
        GL = self.GL
        data = np.ascontiguousarray(np.vstack([near, far]), dtype=np.float32)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.split_vbo)
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        self.near_count, self.far_count = len(near), len(far)

    def _draw_ground(self) -> None:
        """The ground but for its shadowed patch: the near piece without fog, the far piece with it."""
        GL = self.GL
        GL.glBindVertexArray(self.split_vao)
        for program, first, count in (
            (self.grounds[0, 0], 0, self.near_count),
            (self.grounds[0, 1], self.near_count, self.far_count),
        ):
            if count:
                GL.glUseProgram(program)
                GL.glDrawArrays(GL.GL_TRIANGLES, first, count)

    def _draw_robot(self) -> None:
        GL = self.GL
        GL.glUseProgram(self.robot)
        GL.glBindVertexArray(self.robot_vao)
        GL.glDrawElements(GL.GL_TRIANGLES, self.robot_count, GL.GL_UNSIGNED_INT, None)

    def _draw_ground_depth(self) -> None:
        """The ground's depth, and transparent black, into every sample it covers whatever was there: the
        window's clear where the ground fills the view (a scissored clear is a drawn quad in Mesa anyway)."""
        GL = self.GL
        GL.glDepthFunc(GL.GL_ALWAYS)
        GL.glUseProgram(self.ground_depth)
        GL.glBindVertexArray(self.ground_vao)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, 6)
        GL.glDepthFunc(GL.GL_LEQUAL)

    def free(self) -> None:
        self.context.free()
